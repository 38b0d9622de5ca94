import json
import os

import numpy as np
import pytest

from benchmark.data import (
    SceneError, extract_request, load_folder_index, open_folder, open_split, read_scene, read_tags_file,
    scene_to_arrays, write_dataset_split,
)
from benchmark.data import index as index_module
from benchmark.data.folders import list_scene_files
from benchmark.data.summary import summarize
from synthetic_scenes import random_scene
from benchmark.errors import BenchmarkError, InvalidInputError
from benchmark.formats import shifts_pb2 as pb
from data_scenes import blank_scene, moving_vehicle, put_lane, put_pedestrian, put_polygon, set_light

TRACKS = {"Moscow": 1, "Skolkovo": 2, "Innopolis": 3, "AnnArbor": 4, "Modiin": 5, "TelAviv": 6}
RAIN = {"none": 1, "rain": 2, "sleet": 3, "snow": 4}


def _scene(i, track="Moscow", precipitation="none", **kw):
    rng = np.random.default_rng(i)
    return random_scene(rng, f"s{i:03d}", n_vehicles=4, n_pedestrians=1, n_lanes=4, n_roads=1,
                        tags={"track": TRACKS[track], "precipitation": RAIN[precipitation], "season": 2}, **kw)


def _rich_scene():
    """Vehicles, a reversing one, an occluded one, pedestrians, lanes with lights, crosswalks, roads."""
    scene = blank_scene("rich", track=1)
    moving_vehicle(scene, 1, 0.0, 0.0, 5.0, 0.0)
    moving_vehicle(scene, 2, 10.0, 4.0, -2.0, 0.0, yaw=0.0)  # reversing
    moving_vehicle(scene, 3, -8.0, -4.0, 0.0, 3.0, steps=[s for s in range(50) if s not in (23, 24)])  # occluded
    for k in range(3):
        for step in range(50):
            put_pedestrian(scene, step, 100 + k, 3.0 * k, 9.0, v=(0.5, 0.5))
    put_lane(scene, [(-50, 2), (0, 2), (50, 2)], main=1)
    put_lane(scene, [(-50, -2), (50, -2)], left=2, gives_way=True, max_velocity=8.33)
    set_light(scene, 1, pb.STATE_RED)
    set_light(scene, 2, pb.STATE_ENABLED)
    cw = scene.path_graph.crosswalks.add()
    put_polygon(cw.geometry, [(5, -8), (8, -8), (8, 8), (5, 8)])
    cw.control_rules.add(movement_type=1).sections.add(id=1, state=pb.STATE_RED)
    put_polygon(scene.path_graph.road_polygons.add().geometry, [(-60, -10), (60, -10), (60, 10), (-60, 10)])
    for track in (1, 2, 3):
        scene.prediction_requests.add(track_id=track, trajectory_tags=[pb.kMoveForward])
    return scene


def test_folder_round_trip_in_sorted_order(tmp_path):
    scenes = [_rich_scene()] + [_scene(i) for i in range(1, 5)]
    assert write_dataset_split(tmp_path, "train", iter(scenes), shard_size=2) == 5
    files = [name for name, _, _ in list_scene_files(tmp_path, "train")]
    assert files == ["train_pb/0000/0000000.pb", "train_pb/0000/0000001.pb", "train_pb/0001/0000002.pb",
                     "train_pb/0001/0000003.pb", "train_pb/0002/0000004.pb"]
    assert [read_scene(tmp_path / f) for f in files] == scenes
    lines = (tmp_path / "train_tags.txt").read_text().splitlines()
    assert lines[0] == '{"track": "Moscow", "precipitation": "kNoPrecipitation"}'
    assert json.loads(lines[1]) == {"season": "kSpring", "track": "Moscow", "precipitation": "kNoPrecipitation"}
    assert read_tags_file(tmp_path, "train", 5)[0]["day_time"] == "_kUnusedDayTime"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["train_pb", "train_tags.txt"]
    index = open_split(tmp_path, "train", workers=1)
    assert index.track_id[index.request_scene == 0].tolist() == [1, 2, 3]
    arrays = scene_to_arrays(read_scene(tmp_path / files[0]))
    assert extract_request(arrays, 2).state.heading == pytest.approx(np.pi)  # the reversing vehicle
    assert extract_request(arrays, 3).state.offset == -3  # the occluded one, interpolated
    assert arrays.pedestrians.ids.tolist() == [100, 101, 102] and len(arrays.crosswalks) == 1
    with pytest.raises(BenchmarkError, match=r"train_pb already exists"):
        write_dataset_split(tmp_path, "train", [])


def test_index_lists_valid_requests_and_counts_the_rest(tmp_path):
    write_dataset_split(tmp_path, "train", [_scene(i) for i in range(6)])
    index = open_split(tmp_path, "train", workers=1)
    expected_tracks, incomplete = [], 0
    for i in range(6):
        scene = _scene(i)
        for r in scene.prediction_requests:
            present = [any(t.track_id == r.track_id for t in step.tracks) for step in scene.future_vehicle_tracks]
            if all(present):
                expected_tracks.append((scene.id, r.track_id))
            else:
                incomplete += 1
    assert list(zip(index.request_scene_id.tolist(), index.track_id.tolist())) == expected_tracks
    assert index.skipped == {"incomplete_future": incomplete} and incomplete > 0
    assert index.num_scenes == 6 and not index.is_ood.any()
    tags = index.request_tags()
    assert set(tags) >= {"track", "precipitation", "day_time", "season", "sun_phase", "kMoveLeft", "kStationary"}
    assert tags["kMoveLeft"].dtype == bool and (tags["season"] == "kSpring").all()


def test_index_is_cached_and_rebuilt_when_a_file_changes(tmp_path, monkeypatch):
    write_dataset_split(tmp_path, "development", [_scene(i) for i in range(4)])
    builds = []
    real = index_module.build_folder_index
    monkeypatch.setattr(index_module, "build_folder_index", lambda *a, **k: builds.append(1) or real(*a, **k))
    first = load_folder_index(tmp_path, "development", workers=1)
    second = load_folder_index(tmp_path, "development", workers=1)
    assert len(builds) == 1 and (tmp_path / ".bench-cache" / "development.index.npz").exists()
    assert second.track_id.tolist() == first.track_id.tolist()
    assert second.skipped == first.skipped and second.files.tolist() == first.files.tolist()

    path = tmp_path / "development_pb" / "0000" / "0000002.pb"
    scene = read_scene(path)
    del scene.prediction_requests[:]
    path.write_bytes(scene.SerializeToString())
    os.utime(path, ns=(1, 1))  # a different mtime even on a coarse clock
    third = load_folder_index(tmp_path, "development", workers=1)
    assert len(builds) == 2
    assert "s002" not in set(third.scene_id[third.request_scene].tolist())
    assert "s002" in set(first.scene_id[first.request_scene].tolist())


def test_canonical_partition(tmp_path):
    dev = [("Moscow", "none"), ("Moscow", "rain"), ("Skolkovo", "none"), ("Modiin", "snow"), ("Innopolis", "sleet"),
           ("AnnArbor", "none")]
    ev = [("Moscow", "none"), ("AnnArbor", "rain"), ("TelAviv", "sleet"), ("TelAviv", "snow"), ("Skolkovo", "none")]
    write_dataset_split(tmp_path, "development", [_scene(i, t, p) for i, (t, p) in enumerate(dev)])
    write_dataset_split(tmp_path, "evaluation", [_scene(10 + i, t, p) for i, (t, p) in enumerate(ev)])
    ids = {name: open_split(tmp_path, name, workers=1) for name in
           ("dev_in", "dev_shifted", "dev", "eval_in", "eval_shifted", "eval", "development")}
    assert ids["dev_in"].scene_id.tolist() == ["s000"]
    assert ids["dev_shifted"].scene_id.tolist() == ["s002", "s003"]  # sleet and AnnArbor are not in dev
    assert ids["dev"].scene_id.tolist() == ["s000", "s002", "s003"]
    assert ids["dev"].scene_is_ood.tolist() == [False, True, True]
    assert ids["eval_in"].scene_id.tolist() == ["s010"]
    assert ids["eval_shifted"].scene_id.tolist() == ["s011", "s013"]  # sleet is excluded, as in the official code
    assert ids["eval"].is_ood.tolist() == (ids["eval"].request_scene > 0).tolist()
    assert ids["development"].num_scenes == 6 and not ids["development"].is_ood.any()
    with pytest.raises(BenchmarkError, match=r"unknown split 'dev_shfted'.*did you mean 'dev_shifted'"):
        open_split(tmp_path, "dev_shfted")
    with pytest.raises(BenchmarkError, match=r"train_pb does not exist"):
        open_split(tmp_path, "train")


def test_a_folder_without_partition_tags_is_read_whole(tmp_path):
    """A public challenge copy: tag lines without track and precipitation (``{}``, or only the time of day)."""
    scenes = [_scene(i) for i in range(3)]
    for scene in scenes:
        scene.ClearField("scene_tags")
    scenes[1].scene_tags.day_time = pb.kNight
    write_dataset_split(tmp_path, "evaluation", scenes)
    assert (tmp_path / "evaluation_tags.txt").read_text().splitlines() == ["{}", '{"day_time": "kNight"}', "{}"]
    whole = open_split(tmp_path, "eval", workers=1)
    assert whole.scene_id.tolist() == ["s000", "s001", "s002"] and whole.n > 0 and not whole.is_ood.any()
    assert whole.scene_tags["day_time"].tolist() == ["_kUnusedDayTime", "kNight", "_kUnusedDayTime"]
    for part in ("eval_in", "eval_shifted"):
        with pytest.raises(BenchmarkError, match=rf"split '{part}' selects scenes of evaluation by track and "
                           r"precipitation, which no line of .*evaluation_tags.txt sets .*'eval' or 'evaluation'"):
            open_split(tmp_path, part)
    summary = summarize(tmp_path, workers=1)
    assert [(s.split, s.scenes, s.requests, s.ood_requests) for s in summary.splits] == [("eval", 3, whole.n, None)]


def test_scene_and_trajectory_tag_filters(tmp_path):
    write_dataset_split(tmp_path, "development", [_scene(i, t) for i, t in enumerate(["Moscow", "Skolkovo", "Modiin"])])
    every = open_split(tmp_path, "development", workers=1)
    by_map = every.filter(scene_filter={"track": {"Skolkovo", "Modiin"}})
    by_call = every.filter(scene_filter=lambda tags: tags["track"] != "Moscow")
    assert by_map.scene_id.tolist() == by_call.scene_id.tolist() == ["s001", "s002"]
    left = every.filter(trajectory_filter=["kMoveLeft", "kStopping"])
    has = every.trajectory_tags[:, [0, 7]].any(axis=1)
    assert left.n == int(has.sum()) > 0 and left.track_id.tolist() == every.track_id[has].tolist()
    called = every.filter(trajectory_filter=lambda names: "kMoveLeft" in names or "kStopping" in names)
    assert called.track_id.tolist() == left.track_id.tolist()
    with pytest.raises(BenchmarkError, match=r"unknown trajectory tag\(s\) \['kLeft'\]"):
        every.filter(trajectory_filter=["kLeft"])


def test_tags_line_count_mismatch_is_an_error_naming_the_file(tmp_path):
    write_dataset_split(tmp_path, "train", [_scene(i) for i in range(3)])
    tags = tmp_path / "train_tags.txt"
    tags.write_text("".join(tags.read_text().splitlines(keepends=True)[:2]))
    with pytest.raises(SceneError, match=r"train_tags\.txt: has 2 lines but train_pb has 3 scene files"):
        open_split(tmp_path, "train")


def test_bad_scenes_are_reported_together_or_skipped_and_counted(tmp_path):
    missing = blank_scene("no-now", track=1)
    moving_vehicle(missing, 5, 0.0, 0.0, 1.0, 0.0, steps=[0] + list(range(25, 50)))  # only at -25
    moving_vehicle(missing, 6, 0.0, 9.0, 1.0, 0.0)
    missing.prediction_requests.add(track_id=5)
    missing.prediction_requests.add(track_id=6)
    short = blank_scene("short", track=1)
    del short.past_ego_track[3:]
    scenes = [_scene(0), missing, short, _scene(3)]
    write_dataset_split(tmp_path, "train", scenes)
    cut = tmp_path / "train_pb" / "0000" / "0000003.pb"
    cut.write_bytes(cut.read_bytes()[:-7])

    with pytest.raises(InvalidInputError) as info:
        open_split(tmp_path, "train", workers=1)
    text = str(info.value)
    assert info.value.counts() == {"track_missing": 1, "too_few_steps": 1, "corrupt_scene": 1}
    assert "0000001.pb: vehicle track is present only at past step -25" in text and "scene 'no-now', track 5" in text
    assert "0000002.pb: past_ego_track has 3 steps; expected 25 [scene 'short']" in text
    assert "0000003.pb: not a valid Scene protobuf" in text

    index = open_split(tmp_path, "train", skip_invalid=True, workers=1)
    assert index.skipped["track_missing"] == 1 and index.skipped["corrupt_scene"] == 1
    assert index.skipped["too_few_steps"] == 1
    assert ("no-now", 6) in list(zip(index.request_scene_id.tolist(), index.track_id.tolist()))
    assert ("no-now", 5) not in list(zip(index.request_scene_id.tolist(), index.track_id.tolist()))
    assert set(index.request_scene_id.tolist()) == {"s000", "no-now"}


def test_tags_that_disagree_with_the_scene_are_a_problem(tmp_path):
    write_dataset_split(tmp_path, "train", [_scene(0), _scene(1)])
    tags = tmp_path / "train_tags.txt"
    lines = tags.read_text().splitlines()
    tags.write_text(lines[0].replace("Moscow", "TelAviv") + "\n" + lines[1] + "\n")
    with pytest.raises(InvalidInputError, match=r"0000000\.pb: scene_tags differ from line 1 of the tags file "
                                                 r"\(track: Moscow vs TelAviv\)"):
        open_split(tmp_path, "train", workers=1)
    tags.write_text('{"track": "Paris"}\n' + lines[1] + "\n")
    with pytest.raises(SceneError, match=r"train_tags\.txt: line 1: track = 'Paris' is not one of"):
        open_split(tmp_path, "train", workers=1)


def test_scene_files_outside_shards_are_an_error(tmp_path):
    write_dataset_split(tmp_path, "train", [_scene(0)])
    (tmp_path / "train_pb" / "stray.pb").write_bytes(b"")
    with pytest.raises(BenchmarkError, match=r"1 \.pb file\(s\) outside shard sub-folders \(e\.g\. stray\.pb\)"):
        open_split(tmp_path, "train")


def test_scanning_in_worker_processes_equals_serial(tmp_path):
    write_dataset_split(tmp_path, "train", [_scene(i) for i in range(6)])
    serial = index_module.build_folder_index(tmp_path, "train", workers=1)
    tags = read_tags_file(tmp_path, "train", 6)
    jobs = [(str(tmp_path), f, t, i + 1) for i, (f, t) in enumerate(zip(serial.files.tolist(), tags))]
    results = list(index_module.parallel_map(index_module._scan_chunk, jobs, 2, chunk=2))
    assert [r[0] for r in results] == serial.scene_id.tolist()
    assert np.concatenate([r[3] for r in results]).tolist() == serial.track_id.tolist()


def test_a_scene_without_tags_of_its_own_takes_the_tags_file(tmp_path):
    scene = _scene(0)
    scene.ClearField("scene_tags")
    write_dataset_split(tmp_path, "train", [scene])
    (tmp_path / "train_tags.txt").write_text('{"track": "Moscow", "precipitation": "kNoPrecipitation"}\n')
    assert open_split(tmp_path, "train", workers=1).scene_id.tolist() == ["s000"]


def test_a_folder_opens_unfiltered_even_under_a_split_name(tmp_path):
    write_dataset_split(tmp_path, "train", [_scene(0), _scene(1, "Skolkovo")])
    assert open_split(tmp_path, "train", workers=1).scene_id.tolist() == ["s000"]
    assert open_folder(tmp_path, "train", workers=1).scene_id.tolist() == ["s000", "s001"]


def test_a_public_copy_with_a_request_for_an_unknown_track_is_a_problem(tmp_path):
    public = blank_scene("pub", track=1, with_future=False)
    moving_vehicle(public, 5, 0.0, 0.0, 1.0, 0.0, steps=range(25))
    public.prediction_requests.add(track_id=5)
    public.prediction_requests.add(track_id=77)  # never present
    write_dataset_split(tmp_path, "evaluation", [public])
    with pytest.raises(InvalidInputError, match=r"scene 'pub', track 77\]"):
        open_split(tmp_path, "evaluation", workers=1)
    index = open_split(tmp_path, "evaluation", skip_invalid=True, workers=1)
    assert index.track_id.tolist() == [5] and index.skipped == {"track_missing": 1}
    assert not index.has_future.any()
