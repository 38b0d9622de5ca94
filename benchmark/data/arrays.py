"""A parsed ``Scene`` as plain NumPy arrays, converted once.

Everything downstream (request extraction, rendering, the index) works on :class:`SceneArrays`; no
code walks protobuf objects after :func:`scene_to_arrays`. Tracks live on one 50-step grid:
steps 0..24 are the past (24 = the prediction time, the official index -1), steps 25..49 the future.
Coordinates are the scene's global map frame in metres; angles in radians.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmark.data.errors import SceneError
from benchmark.formats import shifts_pb2
from benchmark.formats.tags import SCENE_TAG_FIELDS, TRAJECTORY_TAGS  # noqa: F401  (the data room's names for them)

PAST_STEPS = 25
FUTURE_STEPS = 25
NUM_STEPS = PAST_STEPS + FUTURE_STEPS
NOW = PAST_STEPS - 1  # grid index of the prediction time (past index -1)


@dataclass(frozen=True, eq=False)
class Ragged:
    """Variable-length rows stored as one array: row ``i`` is ``values[offsets[i]:offsets[i + 1]]``.

    Attributes:
        values: (M, ...) the rows concatenated.
        offsets: (R + 1,) int64, ``offsets[0] == 0`` and ``offsets[-1] == M``.
    """

    values: np.ndarray
    offsets: np.ndarray

    def __len__(self) -> int:
        return int(self.offsets.shape[0] - 1)

    def row(self, i: int) -> np.ndarray:
        """Row ``i`` (a view)."""
        return self.values[self.offsets[i] : self.offsets[i + 1]]

    def lengths(self) -> np.ndarray:
        """(R,) int64 row lengths."""
        return np.diff(self.offsets)

    @staticmethod
    def from_rows(rows: list, lengths: list[int], width: int, dtype: type = np.float64) -> Ragged:
        """Build from the concatenated ``rows`` (tuples of ``width``) and the per-row ``lengths``."""
        values = np.array(rows, dtype=dtype).reshape(-1, width)
        offsets = np.zeros(len(lengths) + 1, dtype=np.int64)
        np.cumsum(lengths, out=offsets[1:])
        return Ragged(values, offsets)


@dataclass(frozen=True, eq=False)
class TrackArrays:
    """Tracks of one actor kind on the 50-step grid, one row per track id (sorted).

    Attributes:
        ids: (A,) int64 track ids, ascending.
        valid: (A, 50) bool, True where the track is present at that step.
        order: (A, 50) int32, position of the track in that step's list (-1 where absent); the
            official renderer draws in list order, later boxes over earlier ones.
        position: (A, 50, 2) float64, metres, global frame.
        velocity: (A, 50, 2) float64, m/s, global frame.
        acceleration: (A, 50, 2) float64, m/s^2, global frame (zeros for pedestrians).
        yaw: (A, 50) float64, radians; for pedestrians ``atan2(vy, vx)`` as the official code draws them.
        dimensions: (A, 50, 2) float64, (length, width) in metres.
        Entries where ``valid`` is False are zeros.
    """

    ids: np.ndarray
    valid: np.ndarray
    order: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: np.ndarray
    dimensions: np.ndarray

    def row(self, track_id: int) -> int | None:
        """Row of ``track_id``, or None when the track never appears."""
        i = int(np.searchsorted(self.ids, track_id))
        return i if i < self.ids.shape[0] and self.ids[i] == track_id else None


@dataclass(frozen=True, eq=False)
class SceneArrays:
    """One scene as arrays (see the module docstring for the step grid).

    Attributes:
        scene_id: the scene's id.
        vehicles: other vehicles (``past_vehicle_tracks`` + ``future_vehicle_tracks``).
        pedestrians: ``past_pedestrian_tracks`` + ``future_pedestrian_tracks``.
        ego: the self-driving car as a one-row :class:`TrackArrays`.
        n_future: 25, or 0 for a copy whose futures were held back.
        lanes: lane centre lines, values (P, 2) metres.
        lane_max_velocity: (L,) float32 m/s (as stored, float32 on the wire).
        lane_gives_way: (L,) bool.
        lane_sections: (L, 3) int64 traffic-light section ids (left, main, right); 0 = none.
        crosswalks: crosswalk polygons, values (P, 2).
        crosswalk_rules: rows = crosswalks, values (R,) int64 indices into ``rule_movement``.
        rule_movement: (R,) int64 ``MovementType`` of each control rule.
        rule_sections: rows = rules, values (S, 2) int64 (section id, ``TrafficLightState``).
        roads: road polygons, values (P, 2).
        lights: rows = the 25 past steps, values (S, 2) int64 (section id, state).
        scene_tags: tag field name -> enum name (the enum's zero name where unset).
        request_track_ids: (Q,) int64, in ``prediction_requests`` order.
        request_tags: (Q, 10) bool, column j = ``TRAJECTORY_TAGS[j]``.
    """

    scene_id: str
    vehicles: TrackArrays
    pedestrians: TrackArrays
    ego: TrackArrays
    n_future: int
    lanes: Ragged
    lane_max_velocity: np.ndarray
    lane_gives_way: np.ndarray
    lane_sections: np.ndarray
    crosswalks: Ragged
    crosswalk_rules: Ragged
    rule_movement: np.ndarray
    rule_sections: Ragged
    roads: Ragged
    lights: Ragged
    scene_tags: Mapping[str, str]
    request_track_ids: np.ndarray
    request_tags: np.ndarray

    @property
    def has_future(self) -> bool:
        """True when the scene carries its 25 future steps."""
        return self.n_future == FUTURE_STEPS


def scene_tags_dict(tags: shifts_pb2.SceneTags, scene_id: str = "") -> dict[str, str]:
    """``SceneTags`` as field name -> enum name; unset fields give the enum's zero name."""
    out = {}
    for field in tags.DESCRIPTOR.fields:
        number = getattr(tags, field.name)
        value = field.enum_type.values_by_number.get(number)
        if value is None:
            raise SceneError("bad_tag", f"scene_tags.{field.name} = {number} is not a {field.enum_type.name}",
                             scene_id=scene_id)
        out[field.name] = value.name
    return out


def scene_to_arrays(scene: shifts_pb2.Scene) -> SceneArrays:
    """Convert a parsed ``Scene`` into :class:`SceneArrays`, checking its step counts.

    Raises:
        SceneError: a step list has the wrong length (past lists need 25 steps, future lists 25 or
            none), a track id appears twice in one step, or a tag value is not in its enum.
    """
    sid = scene.id
    check_steps(scene, sid)
    n_future = len(scene.future_vehicle_tracks)
    vehicles = _tracks(
        _enumerate_steps(list(scene.past_vehicle_tracks) + list(scene.future_vehicle_tracks)), False, sid
    )
    pedestrians = _tracks(
        _enumerate_steps(list(scene.past_pedestrian_tracks) + list(scene.future_pedestrian_tracks)), True, sid
    )
    ego_steps = list(scene.past_ego_track) + list(scene.future_ego_track)
    ego = _tracks(((s, 0, t) for s, t in enumerate(ego_steps)), False, sid, single=True)

    return SceneArrays(
        scene_id=sid,
        vehicles=vehicles,
        pedestrians=pedestrians,
        ego=ego,
        n_future=n_future,
        **_lane_arrays(scene.path_graph),
        **_crosswalk_arrays(scene.path_graph),
        roads=_point_lists([polygon.geometry.points for polygon in scene.path_graph.road_polygons]),
        lights=_section_states([step.sections for step in scene.traffic_lights]),
        scene_tags=scene_tags_dict(scene.scene_tags, sid),
        request_track_ids=np.array([r.track_id for r in scene.prediction_requests], dtype=np.int64),
        request_tags=request_tags(scene.prediction_requests, sid),
    )


def _point_lists(lists) -> Ragged:
    """(x, y) rows of several repeated ``Vector3`` fields, one ragged row per field."""
    points: list[tuple[float, float]] = []
    for vectors in lists:
        points.extend((p.x, p.y) for p in vectors)
    return Ragged.from_rows(points, [len(vectors) for vectors in lists], 2)


def _section_states(lists) -> Ragged:
    """(id, state) int64 rows of several repeated ``TrafficLightSection`` fields, one ragged row per field."""
    rows: list[tuple[int, int]] = []
    for sections in lists:
        rows.extend((s.id, s.state) for s in sections)
    return Ragged.from_rows(rows, [len(sections) for sections in lists], 2, np.int64)


def _lane_arrays(graph: shifts_pb2.PathGraph) -> dict[str, Any]:
    """The lane fields of :class:`SceneArrays` from a ``PathGraph``."""
    sections = [(ids.left_section_id, ids.main_section_id, ids.right_section_id)
                for ids in (lane.traffic_light_section_ids for lane in graph.lanes)]
    return {
        "lanes": _point_lists([lane.centers for lane in graph.lanes]),
        "lane_max_velocity": np.array([lane.max_velocity for lane in graph.lanes], dtype=np.float32),
        "lane_gives_way": np.array([lane.gives_way_to_some_lane for lane in graph.lanes], dtype=bool),
        "lane_sections": np.array(sections, dtype=np.int64).reshape(-1, 3),
    }


def _crosswalk_arrays(graph: shifts_pb2.PathGraph) -> dict[str, Any]:
    """The crosswalk fields of :class:`SceneArrays` from a ``PathGraph``: outlines, and their control rules
    (movement type and sections) in crosswalk order."""
    rules = [rule for crosswalk in graph.crosswalks for rule in crosswalk.control_rules]
    rule_counts = [len(crosswalk.control_rules) for crosswalk in graph.crosswalks]
    return {
        "crosswalks": _point_lists([crosswalk.geometry.points for crosswalk in graph.crosswalks]),
        "crosswalk_rules": Ragged(np.arange(len(rules), dtype=np.int64), _offsets(rule_counts)),
        "rule_movement": np.array([rule.movement_type for rule in rules], dtype=np.int64),
        "rule_sections": _section_states([rule.sections for rule in rules]),
    }


def check_steps(scene: shifts_pb2.Scene, sid: str) -> None:
    """Check the step counts: 25 past steps everywhere, 25 or 0 future steps.

    Raises:
        SceneError: kind ``"too_few_steps"`` or ``"too_many_steps"``, naming the list.
    """
    for name in ("past_vehicle_tracks", "past_pedestrian_tracks", "past_ego_track", "traffic_lights"):
        n = len(getattr(scene, name))
        if n != PAST_STEPS:
            raise SceneError("too_few_steps" if n < PAST_STEPS else "too_many_steps",
                             f"{name} has {n} steps; expected {PAST_STEPS}", scene_id=sid)
    for name in ("future_vehicle_tracks", "future_pedestrian_tracks", "future_ego_track"):
        n = len(getattr(scene, name))
        if n not in (0, FUTURE_STEPS):
            raise SceneError("too_few_steps" if n < FUTURE_STEPS else "too_many_steps",
                             f"{name} has {n} steps; expected {FUTURE_STEPS} (or 0 where futures are held back)",
                             scene_id=sid)
    n = len(scene.future_vehicle_tracks)
    for name in ("future_pedestrian_tracks", "future_ego_track"):
        if len(getattr(scene, name)) not in (0, n):
            raise SceneError("too_few_steps", f"{name} has {len(getattr(scene, name))} steps but "
                             f"future_vehicle_tracks has {n}", scene_id=sid)


def _enumerate_steps(steps: list) -> Iterable[tuple[int, int, object]]:
    for s, step in enumerate(steps):
        for k, track in enumerate(step.tracks):
            yield s, k, track


def _offsets(lengths: list[int]) -> np.ndarray:
    offsets = np.zeros(len(lengths) + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    return offsets


def _tracks(
    entries: Iterable[tuple[int, int, object]], pedestrian: bool, sid: str, single: bool = False
) -> TrackArrays:
    keys: list[int] = []
    values: list[float] = []
    # the hot loop of scene conversion: flat lists (one extend per entry) build fastest
    add_key, add_value, atan2 = keys.extend, values.extend, math.atan2
    if pedestrian:
        for s, k, t in entries:
            p, v, d = t.position, t.linear_velocity, t.dimensions
            vx, vy = v.x, v.y
            add_key((s, k, t.track_id))
            add_value((p.x, p.y, vx, vy, 0.0, 0.0, atan2(vy, vx), d.x, d.y))
    else:
        for s, k, t in entries:
            p, v, a, d = t.position, t.linear_velocity, t.linear_acceleration, t.dimensions
            add_key((s, k, t.track_id))
            add_value((p.x, p.y, v.x, v.y, a.x, a.y, t.yaw, d.x, d.y))
    key = np.array(keys, dtype=np.int64).reshape(-1, 3)
    val = np.array(values, dtype=np.float64).reshape(-1, 9)
    steps = key[:, 0]
    if single:
        ids, rows = key[:1, 2], np.zeros(key.shape[0], dtype=np.int64)
    else:
        ids, rows = track_grid(steps, key[:, 2], sid, "pedestrian" if pedestrian else "vehicle")
    n = ids.shape[0]
    valid = np.zeros((n, NUM_STEPS), dtype=bool)
    order = np.full((n, NUM_STEPS), -1, dtype=np.int32)
    grid = np.zeros((n, NUM_STEPS, 9), dtype=np.float64)
    valid[rows, steps] = True
    order[rows, steps] = key[:, 1]
    grid[rows, steps] = val
    return TrackArrays(
        ids=ids.astype(np.int64),
        valid=valid,
        order=order,
        position=grid[..., 0:2],
        velocity=grid[..., 2:4],
        acceleration=grid[..., 4:6],
        yaw=grid[..., 6],
        dimensions=grid[..., 7:9],
    )


def track_grid(steps: np.ndarray, track_ids: np.ndarray, sid: str, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Rows of the step grid for (step, track id) pairs.

    Args:
        steps: (n,) int64 grid step of each entry (0..49).
        track_ids: (n,) int64 track id of each entry.
        sid: the scene id, for errors.
        kind: ``"vehicle"`` or ``"pedestrian"``, for errors.

    Returns:
        ids: (A,) sorted unique track ids; rows: (n,) row of each entry in ``ids``.

    Raises:
        SceneError: kind ``"duplicate_track"`` when a track id appears twice in one step.
    """
    ids, rows = np.unique(track_ids, return_inverse=True)
    rows = rows.reshape(-1)
    cells = np.sort(rows * NUM_STEPS + steps)
    twice = np.flatnonzero(cells[1:] == cells[:-1])
    if twice.size:
        bad = cells[twice[0]]
        step = int(bad % NUM_STEPS)
        when = f"past step {step - PAST_STEPS}" if step < PAST_STEPS else f"future step {step - PAST_STEPS}"
        raise SceneError("duplicate_track", f"{kind} track appears twice at {when}",
                         scene_id=sid, track_id=int(ids[bad // NUM_STEPS]))
    return ids.astype(np.int64), rows


def request_tags(requests, sid: str) -> np.ndarray:
    """(Q, 10) bool trajectory tags of ``prediction_requests`` (column j = ``TRAJECTORY_TAGS[j]``)."""
    tags = np.zeros((len(requests), len(TRAJECTORY_TAGS)), dtype=bool)
    for q, request in enumerate(requests):
        values = list(request.trajectory_tags)
        if any(v < 0 or v >= len(TRAJECTORY_TAGS) for v in values):
            raise SceneError("bad_tag", f"trajectory_tags {values} has a value outside TrajectoryTag 0..9",
                             scene_id=sid, track_id=request.track_id)
        tags[q, values] = True
    return tags
