import struct

import numpy as np
import pytest

from benchmark.data import SceneError, read_scene, write_scene
from synthetic_scenes import random_scene
from benchmark.formats import shifts_pb2


def test_write_then_read_gives_the_same_scene(tmp_path):
    scene = random_scene(np.random.default_rng(1), "round-trip", n_vehicles=3, n_lanes=3)
    write_scene(scene, tmp_path / "a" / "s.pb")
    assert read_scene(tmp_path / "a" / "s.pb") == scene
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["s.pb"]  # no temporary left behind


def test_truncated_file_is_an_error_naming_it(tmp_path):
    data = random_scene(np.random.default_rng(2), "cut", n_vehicles=2, n_lanes=2).SerializeToString()
    path = tmp_path / "cut.pb"
    path.write_bytes(data[: len(data) // 2 + 3])
    with pytest.raises(SceneError, match=r"cut\.pb: not a valid Scene protobuf .*truncated or corrupt"):
        read_scene(path)


def test_empty_and_missing_files_are_errors(tmp_path):
    (tmp_path / "empty.pb").write_bytes(b"")
    with pytest.raises(SceneError, match=r"empty\.pb: file is empty"):
        read_scene(tmp_path / "empty.pb")
    with pytest.raises(SceneError, match=r"nope\.pb: cannot read scene file"):
        read_scene(tmp_path / "nope.pb")


def _varint(data: bytes, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        b = data[i]
        value |= (b & 0x7F) << shift
        i += 1
        shift += 7
        if not b & 0x80:
            return value, i


def _fields(data: bytes) -> list[tuple[int, int, object]]:
    """Decode one message level by hand: (field number, wire type, raw value)."""
    out, i = [], 0
    while i < len(data):
        key, i = _varint(data, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _varint(data, i)
        elif wire == 1:
            value, i = data[i : i + 8], i + 8
        elif wire == 2:
            n, i = _varint(data, i)
            value, i = data[i : i + n], i + n
        elif wire == 5:
            value, i = data[i : i + 4], i + 4
        else:
            raise AssertionError(f"unexpected wire type {wire}")
        out.append((number, wire, value))
    return out


def test_wire_format_matches_the_published_field_numbers():
    scene = shifts_pb2.Scene(id="ab")
    step = scene.past_vehicle_tracks.add()
    track = step.tracks.add(track_id=7, yaw=1.25)
    track.position.x = 10_000.5
    track.linear_acceleration.y = -2.0
    scene.prediction_requests.add(track_id=7, trajectory_tags=[shifts_pb2.kMoveLeft, shifts_pb2.kStopping])
    lane = scene.path_graph.lanes.add(max_velocity=15.5, gives_way_to_some_lane=True)
    lane.traffic_light_section_ids.main_section_id = 3
    scene.scene_tags.track = shifts_pb2.AnnArbor
    scene.scene_tags.precipitation = shifts_pb2.kSnow

    top = _fields(scene.SerializeToString())
    assert [(n, w) for n, w, _ in top] == [(1, 2), (2, 2), (6, 2), (7, 2), (9, 2)]
    assert top[0][2] == b"ab"  # Scene.id = 1, string
    (tracks,) = [v for n, _, v in top if n == 2]  # past_vehicle_tracks = 2 -> VehicleTracks.tracks = 1
    (_, wire, vehicle), = _fields(tracks)
    fields = {n: (w, v) for n, w, v in _fields(vehicle)}
    assert fields[1] == (0, 7)  # VehicleTrack.track_id = 1, varint
    assert fields[6][0] == 1 and struct.unpack("<d", fields[6][1])[0] == 1.25  # yaw = 6, double
    (px,) = [struct.unpack("<d", v)[0] for n, _, v in _fields(fields[2][1]) if n == 1]  # position = 2, Vector3.x = 1
    assert px == 10_000.5
    assert [(n, struct.unpack("<d", v)[0]) for n, _, v in _fields(fields[5][1])] == [(2, -2.0)]  # acceleration = 5
    (request,) = [v for n, _, v in top if n == 6]  # prediction_requests = 6
    req = _fields(request)
    assert req[0][:2] == (1, 0) and req[0][2] == 7
    assert req[1][:2] == (2, 2) and list(req[1][2]) == [0, 7]  # trajectory_tags = 2, packed enums
    (graph,) = [v for n, _, v in top if n == 7]  # path_graph = 7 -> lanes = 1
    lane_fields = {n: (w, v) for n, w, v in _fields(_fields(graph)[0][2])}
    assert lane_fields[2][0] == 5 and struct.unpack("<f", lane_fields[2][1])[0] == 15.5  # max_velocity = 2, float
    assert lane_fields[3] == (0, 1)  # gives_way_to_some_lane = 3
    assert _fields(lane_fields[4][1]) == [(2, 0, 3)]  # traffic_light_section_ids.main_section_id = 2
    (tags,) = [v for n, _, v in top if n == 9]  # scene_tags = 9: track = 3 (AnnArbor = 4), precipitation = 5
    assert _fields(tags) == [(3, 0, 4), (5, 0, 4)]
