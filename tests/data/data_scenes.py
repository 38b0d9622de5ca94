"""Hand-built Shifts scenes for the data tests: blank scenes and helpers that place objects."""

from __future__ import annotations

from benchmark.formats import shifts_pb2

ORIGIN = (10_000.0, 20_000.0)  # global magnitudes as in real scenes; exactly representable offsets


def blank_scene(
    scene_id: str = "scene", *, with_future: bool = True, track: int = 1, precipitation: int = 1
) -> shifts_pb2.Scene:
    """25 past steps (and 25 future steps) with no actors, the ego parked 1 km away, empty lights."""
    scene = shifts_pb2.Scene(id=scene_id)
    scene.scene_tags.track = track
    scene.scene_tags.precipitation = precipitation
    for _ in range(25):
        scene.past_vehicle_tracks.add()
        scene.past_pedestrian_tracks.add()
        scene.traffic_lights.add()
        ego = scene.past_ego_track.add(track_id=0)
        ego.position.x, ego.position.y = ORIGIN[0] + 1000.0, ORIGIN[1] + 1000.0
        ego.dimensions.x, ego.dimensions.y = 4.5, 2.0
        if with_future:
            scene.future_vehicle_tracks.add()
            scene.future_pedestrian_tracks.add()
            scene.future_ego_track.add(track_id=0).CopyFrom(ego)
    return scene


def put_vehicle(scene, step: int, track_id: int, x: float, y: float, *, yaw: float = 0.0, v=(0.0, 0.0),
                a=(0.0, 0.0), length: float = 4.0, width: float = 2.0) -> shifts_pb2.VehicleTrack:
    """Add a vehicle at grid step ``step`` (0..24 past, 24 = prediction time, 25..49 future); x, y
    are offsets from ``ORIGIN`` in metres."""
    lists = scene.past_vehicle_tracks if step < 25 else scene.future_vehicle_tracks
    t = lists[step if step < 25 else step - 25].tracks.add(track_id=track_id, yaw=yaw)
    t.position.x, t.position.y = ORIGIN[0] + x, ORIGIN[1] + y
    t.linear_velocity.x, t.linear_velocity.y = v
    t.linear_acceleration.x, t.linear_acceleration.y = a
    t.dimensions.x, t.dimensions.y, t.dimensions.z = length, width, 1.5
    return t


def put_pedestrian(scene, step: int, track_id: int, x: float, y: float, *, v=(1.0, 0.0), size: float = 1.0):
    """Add a pedestrian (square of ``size`` metres) at grid step ``step``."""
    lists = scene.past_pedestrian_tracks if step < 25 else scene.future_pedestrian_tracks
    t = lists[step if step < 25 else step - 25].tracks.add(track_id=track_id)
    t.position.x, t.position.y = ORIGIN[0] + x, ORIGIN[1] + y
    t.linear_velocity.x, t.linear_velocity.y = v
    t.dimensions.x, t.dimensions.y = size, size
    return t


def put_lane(scene, points, *, max_velocity: float = 15.0, gives_way: bool = False, main: int = 0, left: int = 0,
             right: int = 0) -> shifts_pb2.Lane:
    """Add a lane through ``points`` (offsets from ``ORIGIN``)."""
    lane = scene.path_graph.lanes.add(max_velocity=max_velocity, gives_way_to_some_lane=gives_way)
    for x, y in points:
        p = lane.centers.add()
        p.x, p.y = ORIGIN[0] + x, ORIGIN[1] + y
    ids = lane.traffic_light_section_ids
    ids.main_section_id, ids.left_section_id, ids.right_section_id = main, left, right
    return lane


def put_polygon(polygon: shifts_pb2.Polygon, points) -> None:
    for x, y in points:
        p = polygon.points.add()
        p.x, p.y = ORIGIN[0] + x, ORIGIN[1] + y


def set_light(scene, section: int, state: int, steps=range(25)) -> None:
    """Give light section ``section`` the ``state`` at the past ``steps``."""
    for s in steps:
        scene.traffic_lights[s].sections.add(id=section, state=state)


def moving_vehicle(scene, track_id: int, x0: float, y0: float, vx: float, vy: float, *, steps=range(50), yaw=None,
                   **kw) -> None:
    """A vehicle moving at constant velocity, at (x0, y0) at the prediction time (grid step 24)."""
    import math

    heading = math.atan2(vy, vx) if yaw is None else yaw
    for s in steps:
        t = (s - 24) * 0.2
        put_vehicle(scene, s, track_id, x0 + vx * t, y0 + vy * t, yaw=heading, v=(vx, vy), **kw)
