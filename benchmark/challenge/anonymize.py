"""A scene as published in a challenge copy: moved by its own rigid motion, renumbered, renamed by a key.

Every scene gets a rigid motion of the plane drawn from a secret key and its original id: a turn by
``theta`` about the ego's position at the prediction time ``c``, which then lands on a uniform point
``u`` of the square ``PLACEMENT_RANGE_M`` squared. Positions (vehicles, pedestrians, the ego, lane
centres, crosswalk and road polygons) map to ``R(theta) (x - c) + u``, velocities and accelerations
to ``R(theta) v``, yaws to ``yaw + theta`` (plus a whole number of turns fixed per track, which keeps a
track's first yaw in [-pi, pi) and the differences between its steps, which the latest-state
interpolation uses, as they were); heights and dimensions are kept. An agent frame maps ``x`` to
``R(-heading) (x - p)``: ``x`` and ``p`` move together and the heading turns by ``theta``, so every
agent-frame quantity (history, velocity, acceleration, ground truth) is unchanged up to rounding.
:func:`anonymize_scene` checks that for the requests it is given and, on the rare request whose frame
flips (a velocity perpendicular to the yaw, where rounding decides the sign of ``v . yaw``), draws
another turn, then keeps the scene unturned.

Track ids (vehicles, pedestrians, the ego) and traffic-light section ids are replaced per scene by
distinct random numbers, and the scene id by a keyed hash of the original id: the original numbers
follow the simulation run and the district's size, so they would name the city.
"""

from __future__ import annotations

import hashlib
import hmac
import math
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from benchmark.data.arrays import SceneArrays, scene_to_arrays
from benchmark.data.requests import extract_request
from benchmark.errors import BenchmarkError
from benchmark.formats import shifts_pb2

PLACEMENT_RANGE_M = (4000.0, 46000.0)  # the square the simulated world places its districts in
ID_RANGE = (1, 2**31)  # relabelled track and section ids: [low, high), within every id type of the format
FRAME_TOLERANCE_M = 1e-6  # largest agent-frame difference (m, m/s, m/s^2) a moved scene may show
ROTATION_DRAWS = 4  # turns tried before a scene is kept unturned (translation alone never flips a frame)
_TAU = 2.0 * math.pi


@dataclass(frozen=True)
class SceneMotion:
    """A rigid motion ``x -> R(theta) (x - centre) + target`` of the plane.

    Attributes:
        theta: turn in radians.
        centre: (x, y) metres in the original frame (the ego at the prediction time).
        target: (x, y) metres where ``centre`` lands.
    """

    theta: float
    centre: tuple[float, float]
    target: tuple[float, float]

    def move_points(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) global points in metres -> (..., 2) moved points."""
        return self.turn_vectors(np.asarray(points, np.float64) - self.centre) + self.target

    def turn_vectors(self, vectors: np.ndarray) -> np.ndarray:
        """(..., 2) vectors (velocities, accelerations) -> (..., 2) turned by ``theta``."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        v = np.asarray(vectors, np.float64)
        return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def public_scene_id(key: bytes, scene_id: str) -> str:
    """The public id of a scene: 40 hex digits of HMAC-SHA256 under ``key`` (the length of the world's ids)."""
    return hmac.new(key, b"scene-id\0" + scene_id.encode(), hashlib.sha256).hexdigest()[:40]


def scene_rng(key: bytes, scene_id: str) -> np.random.Generator:
    """The generator of one scene's motion and ids, seeded by HMAC-SHA256 of its original id under ``key``."""
    digest = hmac.new(key, b"scene-draws\0" + scene_id.encode(), hashlib.sha256).digest()
    return np.random.default_rng(int.from_bytes(digest, "little"))


def draw_motion(rng: np.random.Generator, centre: tuple[float, float], *, turn: bool = True) -> SceneMotion:
    """A motion taking ``centre`` to a uniform point of the placement square, turned uniformly in [-pi, pi)
    (or not at all, ``turn=False``)."""
    target = rng.uniform(*PLACEMENT_RANGE_M, size=2)
    theta = float(rng.uniform(-math.pi, math.pi)) if turn else 0.0
    return SceneMotion(theta, (float(centre[0]), float(centre[1])), (float(target[0]), float(target[1])))


class _Mover:
    """``motion`` applied to protobuf vectors in place, in plain floats (the same operations as
    :meth:`SceneMotion.move_points`, in the same order)."""

    def __init__(self, motion: SceneMotion) -> None:
        self.c, self.s = math.cos(motion.theta), math.sin(motion.theta)
        (self.cx, self.cy), (self.tx, self.ty) = motion.centre, motion.target

    def point(self, vec: shifts_pb2.Vector3) -> None:
        dx, dy = vec.x - self.cx, vec.y - self.cy
        vec.x, vec.y = self.c * dx - self.s * dy + self.tx, self.s * dx + self.c * dy + self.ty

    def vector(self, owner, field: str) -> None:
        if owner.HasField(field):  # an absent vector stays absent (setting zeros would add it)
            vec = getattr(owner, field)
            vec.x, vec.y = self.c * vec.x - self.s * vec.y, self.s * vec.x + self.c * vec.y


def move_scene(scene: shifts_pb2.Scene, motion: SceneMotion) -> shifts_pb2.Scene:
    """A copy of ``scene`` with every position, velocity, acceleration and yaw moved by ``motion``."""
    out = shifts_pb2.Scene()
    out.CopyFrom(scene)
    mover = _Mover(motion)
    turns: dict[tuple[str, int], float] = {}  # whole turns added to each track's yaws

    def yaw(kind: str, track: shifts_pb2.VehicleTrack) -> None:
        new = track.yaw + motion.theta
        shift = turns.setdefault((kind, track.track_id), -_TAU * math.floor((new + math.pi) / _TAU))
        track.yaw = new + shift

    for step in [*out.past_vehicle_tracks, *out.future_vehicle_tracks]:
        for track in step.tracks:
            mover.point(track.position)
            mover.vector(track, "linear_velocity")
            mover.vector(track, "linear_acceleration")
            yaw("vehicle", track)
    for step in [*out.past_pedestrian_tracks, *out.future_pedestrian_tracks]:
        for track in step.tracks:
            mover.point(track.position)
            mover.vector(track, "linear_velocity")
    for track in [*out.past_ego_track, *out.future_ego_track]:
        mover.point(track.position)
        mover.vector(track, "linear_velocity")
        mover.vector(track, "linear_acceleration")
        yaw("ego", track)
    graph = out.path_graph
    for points in [*(lane.centers for lane in graph.lanes),
                   *(item.geometry.points for item in [*graph.crosswalks, *graph.road_polygons])]:
        for p in points:
            mover.point(p)
    return out


def _relabel(ids: Collection[int], rng: np.random.Generator) -> dict[int, int]:
    """Sorted ``ids`` -> distinct uniform draws from ``ID_RANGE``."""
    ordered = sorted(set(ids))
    drawn = rng.choice(ID_RANGE[1] - ID_RANGE[0], size=len(ordered), replace=False) + ID_RANGE[0]
    return dict(zip(ordered, drawn.tolist()))


def relabel_ids(scene: shifts_pb2.Scene, rng: np.random.Generator) -> tuple[shifts_pb2.Scene, dict[int, int]]:
    """A copy of ``scene`` with new track ids and traffic-light section ids.

    Vehicles, pedestrians and the ego draw from one pool, so no two of them share an id; section id 0
    (no section) stays 0.

    Returns:
        The relabelled copy and the vehicle map (original track id -> new id), which the requests use.
    """
    out = shifts_pb2.Scene()
    out.CopyFrom(scene)
    vehicles = [t for s in [*out.past_vehicle_tracks, *out.future_vehicle_tracks] for t in s.tracks]
    pedestrians = [t for s in [*out.past_pedestrian_tracks, *out.future_pedestrian_tracks] for t in s.tracks]
    egos = [*out.past_ego_track, *out.future_ego_track]
    keys = ({("v", t.track_id) for t in vehicles} | {("v", r.track_id) for r in out.prediction_requests}
            | {("p", t.track_id) for t in pedestrians} | {("e", t.track_id) for t in egos})
    new = _relabel(keys, rng)
    for kind, tracks in (("v", vehicles), ("p", pedestrians), ("e", egos)):
        for t in tracks:
            t.track_id = new[(kind, t.track_id)]
    for r in out.prediction_requests:
        r.track_id = new[("v", r.track_id)]

    lanes = [lane.traffic_light_section_ids for lane in out.path_graph.lanes]
    sections = [s for step in out.traffic_lights for s in step.sections]
    sections += [s for cw in out.path_graph.crosswalks for rule in cw.control_rules for s in rule.sections]
    ids = {s.id for s in sections} | {getattr(x, f) for x in lanes for f in _LANE_SECTIONS}
    section = _relabel(ids - {0}, rng)
    section[0] = 0
    for s in sections:
        s.id = section[s.id]
    for x in lanes:
        for f in _LANE_SECTIONS:
            setattr(x, f, section[getattr(x, f)])
    return out, {k[1]: v for k, v in new.items() if k[0] == "v"}


_LANE_SECTIONS = ("left_section_id", "main_section_id", "right_section_id")


def frame_deviation(original: SceneArrays, moved: SceneArrays, tracks: dict[int, int]) -> float:
    """Largest difference between the agent-frame quantities of the requests of two copies of a scene.

    Args:
        original, moved: the scene before and after :func:`move_scene` (and relabelling).
        tracks: original track id -> its id in ``moved``, for the requests to compare.

    Returns:
        The largest absolute difference over the history (observed steps), velocity, acceleration and,
        where both have futures, the ground truth: metres, m/s or m/s^2. 0.0 without requests.
    """
    worst = 0.0
    for a_id, b_id in tracks.items():
        a, b = extract_request(original, a_id), extract_request(moved, b_id)
        pairs = [(a.history[a.history_mask], b.history[b.history_mask]), (a.velocity, b.velocity),
                 (a.acceleration, b.acceleration)]
        if a.ground_truth is not None and b.ground_truth is not None:
            pairs.append((a.ground_truth, b.ground_truth))
        worst = max([worst, *(float(np.max(np.abs(x - y), initial=0.0)) for x, y in pairs)])
    return worst


def anonymize_scene(scene: shifts_pb2.Scene, key: bytes, check_tracks: Collection[int] = ()) -> tuple[
        shifts_pb2.Scene, dict[int, int], SceneMotion]:
    """The scene moved, renumbered and renamed as in a public copy (its futures and tags untouched).

    Args:
        scene: a full, valid scene (not modified).
        key: the secret of the copy; the same key and scene give the same result.
        check_tracks: original vehicle track ids whose agent frame must survive the motion (the scored
            requests): each must agree within ``FRAME_TOLERANCE_M`` with the original scene's.

    Returns:
        The public scene, the vehicle map (original track id -> public id) and the motion used.

    Raises:
        BenchmarkError: even the unturned motion changes an agent frame (not expected: translation
            leaves velocities and yaws as they were).
    """
    rng = scene_rng(key, scene.id)
    renamed, vehicles = relabel_ids(scene, rng)
    renamed.id = public_scene_id(key, scene.id)
    centre = scene.past_ego_track[-1].position if scene.past_ego_track else shifts_pb2.Vector3()
    checks = {t: vehicles[t] for t in check_tracks}
    original = scene_to_arrays(scene) if checks else None
    worst = 0.0
    for attempt in range(ROTATION_DRAWS + 1):
        motion = draw_motion(rng, (centre.x, centre.y), turn=attempt < ROTATION_DRAWS)
        moved = move_scene(renamed, motion)
        worst = 0.0 if original is None else frame_deviation(original, scene_to_arrays(moved), checks)
        if worst <= FRAME_TOLERANCE_M:
            return moved, vehicles, motion
    raise BenchmarkError(f"scene {scene.id}: moving it changes an agent frame by {worst:.3g} (expected at most "
                         f"{FRAME_TOLERANCE_M:g}); it cannot be published")
