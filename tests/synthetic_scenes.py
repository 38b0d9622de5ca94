"""Random scenes in the Shifts format, for tests and speed benchmarks (not a simulator).

The scenes have the sizes of real Shifts scenes (tens of lanes of 2..45 points, a few road
polygons of 100..250 points, a dozen vehicles, a few pedestrians, lights at every past step) and
include the awkward cases: tracks that appear late or vanish (interpolation, invalid requests),
vehicles that reverse (yaw flip) and lanes controlled by traffic-light sections.
"""

from __future__ import annotations

import numpy as np

from benchmark.data.arrays import FUTURE_STEPS, PAST_STEPS, TRAJECTORY_TAGS
from benchmark.formats import shifts_pb2

STEP_S = 0.2
ORIGIN = np.array([10_000.0, 20_000.0])  # real scenes sit at global magnitudes around 1e4 m


def _set_xy(vec: shifts_pb2.Vector3, xy) -> None:
    vec.x, vec.y = float(xy[0]), float(xy[1])


def random_scene(
    rng: np.random.Generator,
    scene_id: str,
    *,
    n_vehicles: int = 12,
    n_pedestrians: int = 4,
    n_lanes: int = 40,
    n_crosswalks: int = 4,
    n_roads: int = 3,
    with_future: bool = True,
    tags: dict[str, int] | None = None,
) -> shifts_pb2.Scene:
    """A random scene; the same generator state gives the same scene.

    Args:
        rng: the randomness.
        scene_id: the scene's id.
        n_vehicles: vehicles besides the ego; each gets a prediction request.
        n_pedestrians, n_lanes, n_crosswalks, n_roads: object counts.
        with_future: False leaves the future lists empty, like a public challenge copy.
        tags: ``SceneTags`` field -> enum value; default Moscow, no precipitation.
    """
    scene = shifts_pb2.Scene(id=scene_id)
    for name, value in (tags or {"track": 1, "precipitation": 1, "day_time": 3, "season": 3}).items():
        setattr(scene.scene_tags, name, value)
    steps = PAST_STEPS + (FUTURE_STEPS if with_future else 0)
    t = (np.arange(steps) - (PAST_STEPS - 1)) * STEP_S  # seconds, 0 at the prediction time
    _add_ego(scene, rng, t)
    for _ in range(PAST_STEPS):
        scene.past_vehicle_tracks.add()
        scene.past_pedestrian_tracks.add()
    for _ in range(steps - PAST_STEPS):
        scene.future_vehicle_tracks.add()
        scene.future_pedestrian_tracks.add()
    for k in range(n_vehicles):
        _add_vehicle(scene, rng, t, 10 + 7 * k, with_future)
    for k in range(n_pedestrians):
        _add_pedestrian(scene, rng, t, 1000 + k)
    for _ in range(n_lanes):
        _add_lane(scene.path_graph, rng)
    for _ in range(n_crosswalks):
        _add_crosswalk(scene.path_graph, rng)
    for _ in range(n_roads):
        _add_road(scene.path_graph, rng)
    _add_lights(scene, rng)
    return scene


def _motion(t: np.ndarray, start, heading: float, speed: float, accel: float) -> tuple[np.ndarray, ...]:
    """(S, 2) positions, velocities and accelerations of a straight run at constant acceleration."""
    s = speed * t + 0.5 * accel * t * t
    direction = np.array([np.cos(heading), np.sin(heading)])
    pos = start + s[:, None] * direction
    vel = (speed + accel * t)[:, None] * direction
    return pos, vel, np.broadcast_to(accel * direction, vel.shape)


def _step_tracks(scene: shifts_pb2.Scene, i: int, vehicles: bool):
    """The vehicle (or pedestrian) track list of step i of the scene, past or future."""
    if vehicles:
        lists = scene.past_vehicle_tracks if i < PAST_STEPS else scene.future_vehicle_tracks
    else:
        lists = scene.past_pedestrian_tracks if i < PAST_STEPS else scene.future_pedestrian_tracks
    return lists[i if i < PAST_STEPS else i - PAST_STEPS].tracks


def _add_ego(scene: shifts_pb2.Scene, rng: np.random.Generator, t: np.ndarray) -> None:
    ego_pos, ego_vel, ego_acc = _motion(t, ORIGIN, rng.uniform(-np.pi, np.pi), rng.uniform(0, 12), 0.0)
    ego_yaw = float(np.arctan2(ego_vel[-1, 1], ego_vel[-1, 0]))
    for i in range(t.shape[0]):
        track = (scene.past_ego_track if i < PAST_STEPS else scene.future_ego_track).add()
        _set_xy(track.position, ego_pos[i])
        _set_xy(track.linear_velocity, ego_vel[i])
        _set_xy(track.linear_acceleration, ego_acc[i])
        track.yaw = ego_yaw
        track.dimensions.x, track.dimensions.y, track.dimensions.z = 4.8, 2.0, 1.6


def _add_vehicle(scene: shifts_pb2.Scene, rng: np.random.Generator, t: np.ndarray, track_id: int,
                 with_future: bool) -> None:
    """A vehicle with its prediction request; some reverse, appear late, vanish or leave early."""
    steps = t.shape[0]
    heading = rng.uniform(-np.pi, np.pi)
    speed, accel = rng.uniform(0, 15), rng.uniform(-2, 2)
    reversing = rng.random() < 0.1
    pos, vel, acc = _motion(t, ORIGIN + rng.uniform(-60, 60, 2), heading, -speed if reversing else speed, accel)
    yaw = heading + rng.normal(0, 0.05)
    length, width = rng.uniform(3.8, 12.0), rng.uniform(1.7, 2.6)
    present = np.ones(steps, dtype=bool)
    kind = rng.random()
    if kind < 0.15:  # appears late or is occluded around the prediction time
        present[rng.integers(PAST_STEPS - 6, PAST_STEPS) :PAST_STEPS] = False
    elif kind < 0.25 and with_future:  # leaves the scene before the horizon
        present[rng.integers(PAST_STEPS + 1, steps) :] = False
    elif kind < 0.35:
        present[: rng.integers(1, PAST_STEPS - 2)] = False
    for i in np.flatnonzero(present):
        track = _step_tracks(scene, i, vehicles=True).add(track_id=track_id, yaw=yaw + 0.01 * t[i])
        _set_xy(track.position, pos[i])
        _set_xy(track.linear_velocity, vel[i])
        _set_xy(track.linear_acceleration, acc[i])
        track.dimensions.x, track.dimensions.y, track.dimensions.z = length, width, 1.7
    request = scene.prediction_requests.add(track_id=track_id)
    request.trajectory_tags.extend(sorted(rng.choice(len(TRAJECTORY_TAGS), rng.integers(1, 4), replace=False)))


def _add_pedestrian(scene: shifts_pb2.Scene, rng: np.random.Generator, t: np.ndarray, track_id: int) -> None:
    pos, vel, _ = _motion(t, ORIGIN + rng.uniform(-40, 40, 2), rng.uniform(-np.pi, np.pi), rng.uniform(0, 2), 0.0)
    for i in range(t.shape[0]):
        track = _step_tracks(scene, i, vehicles=False).add(track_id=track_id)
        _set_xy(track.position, pos[i])
        _set_xy(track.linear_velocity, vel[i])
        track.dimensions.x, track.dimensions.y, track.dimensions.z = 0.6, 0.6, 1.8


def _add_lane(graph: shifts_pb2.PathGraph, rng: np.random.Generator) -> None:
    """A gently curving lane of 2..45 centre points; 40% are controlled by traffic-light sections."""
    n = int(rng.integers(2, 46))
    start = ORIGIN + rng.uniform(-150, 150, 2)
    angle = rng.uniform(-np.pi, np.pi) + np.cumsum(rng.normal(0, 0.05, n))
    points = start + np.cumsum(rng.uniform(0.3, 6.0, n)[:, None] * np.stack([np.cos(angle), np.sin(angle)], 1), 0)
    lane = graph.lanes.add(max_velocity=float(rng.choice([8.33, 15.0, 15.56])),
                           gives_way_to_some_lane=bool(rng.random() < 0.12))
    for p in points:
        _set_xy(lane.centers.add(), p)
    r = rng.random()
    if r < 0.3:
        lane.traffic_light_section_ids.main_section_id = int(rng.integers(1, 9))
    elif r < 0.4:
        lane.traffic_light_section_ids.main_section_id = int(rng.integers(1, 9))
        lane.traffic_light_section_ids.left_section_id = int(rng.integers(1, 9))


def _add_crosswalk(graph: shifts_pb2.PathGraph, rng: np.random.Generator) -> None:
    """A 4 m x 12 m crosswalk; 60% have a control rule."""
    centre, angle = ORIGIN + rng.uniform(-50, 50, 2), rng.uniform(0, np.pi)
    crosswalk = graph.crosswalks.add()
    c, s = np.cos(angle), np.sin(angle)
    for u, v in ((-2, -6), (2, -6), (2, 6), (-2, 6)):
        _set_xy(crosswalk.geometry.points.add(), centre + (c * u - s * v, s * u + c * v))
    if rng.random() < 0.6:
        rule = crosswalk.control_rules.add(movement_type=int(rng.integers(0, 3)))
        rule.sections.add(id=int(rng.integers(1, 9)), state=int(rng.choice([1, 4])))


def _add_road(graph: shifts_pb2.PathGraph, rng: np.random.Generator) -> None:
    n = int(rng.integers(100, 251))
    angle = np.linspace(0, 2 * np.pi, n, endpoint=False)
    # a smooth, lobed outline: real road polygons are long boundaries, not random spikes
    radius = rng.uniform(60, 120) * (1 + 0.5 * np.sin(rng.integers(2, 6) * angle + rng.uniform(0, 6)))
    centre = ORIGIN + rng.uniform(-30, 30, 2)
    polygon = graph.road_polygons.add()
    for a, r in zip(angle, radius):
        _set_xy(polygon.geometry.points.add(), centre + r * np.array([np.cos(a), np.sin(a)]))


def _add_lights(scene: shifts_pb2.Scene, rng: np.random.Generator) -> None:
    """Eight light sections at every past step; each may change every 2 s."""
    states = rng.integers(0, 12, 8)
    for i in range(PAST_STEPS):
        step = scene.traffic_lights.add()
        if i % 10 == 0:
            states = np.where(rng.random(8) < 0.3, rng.integers(0, 12, 8), states)
        for section in range(1, 9):
            step.sections.add(id=section, state=int(states[section - 1]))
