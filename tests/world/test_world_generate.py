"""End to end on the tiny preset: layout, parsing, requests, determinism, resumption."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from benchmark.errors import BenchmarkError
from benchmark.formats import shifts_pb2 as pb
from benchmark.world.generate import GenerationInterrupted, generate, generate_split, plan_runs
from benchmark.world.presets import preset
from benchmark.world.runs import RunSpec, derive_seed, execute_run, prepare_district

SPLITS = ("train", "development", "evaluation")


def _files(root: Path, splits: tuple[str, ...] = SPLITS) -> dict[str, bytes]:
    out = {}
    for split in splits:
        for f in sorted((root / f"{split}_pb").glob("*/*.pb")):
            out[str(f.relative_to(root))] = f.read_bytes()
        out[f"{split}_tags.txt"] = (root / f"{split}_tags.txt").read_bytes()
    return out


def test_layout_and_scenes_parse(tiny_root: Path):
    total_requests = 0
    for split in SPLITS:
        files = sorted((tiny_root / f"{split}_pb").glob("*/*.pb"))
        lines = (tiny_root / f"{split}_tags.txt").read_text().splitlines()
        assert len(files) == len(lines) > 0, split
        for f, line in zip(files, lines):
            scene = pb.Scene.FromString(f.read_bytes())
            assert scene.id == f.stem
            assert len(scene.past_vehicle_tracks) == 25 and len(scene.future_vehicle_tracks) == 25
            assert len(scene.past_ego_track) == 25 and len(scene.future_ego_track) == 25
            assert len(scene.traffic_lights) == 25
            assert all(t.track_id == 0 for t in scene.past_ego_track)
            ids_t0 = {t.track_id for t in scene.past_vehicle_tracks[-1].tracks}
            assert 0 not in ids_t0
            for r in scene.prediction_requests:
                assert r.track_id in ids_t0
                assert all(r.track_id in {t.track_id for t in step.tracks} for step in scene.future_vehicle_tracks)
            assert len(scene.prediction_requests) > 0 and len(scene.path_graph.lanes) > 0
            assert len(scene.path_graph.road_polygons) > 0
            tags = json.loads(line)
            assert tags["track"] == pb.Track.Name(scene.scene_tags.track)
            assert tags["precipitation"] == pb.Precipitation.Name(scene.scene_tags.precipitation)
            assert tags["day_time"] == pb.DayTimeTag.Name(scene.scene_tags.day_time)
            total_requests += len(scene.prediction_requests)
    manifest = json.loads((tiny_root / "manifest.json").read_text())
    assert sum(c["requests"] for c in manifest["splits"].values()) == total_requests
    assert total_requests >= 20  # "a few dozen"


def test_canonical_partition(tiny_root: Path):
    def tracks(split):
        return {json.loads(line)["track"] for line in (tiny_root / f"{split}_tags.txt").read_text().splitlines()}

    train = [json.loads(line) for line in (tiny_root / "train_tags.txt").read_text().splitlines()]
    assert {(t["track"], t["precipitation"]) for t in train} == {("Moscow", "kNoPrecipitation")}
    assert "Moscow" in tracks("development") and tracks("development") <= {"Moscow", "Skolkovo", "Innopolis", "Modiin"}
    assert "Moscow" in tracks("evaluation") and tracks("evaluation") <= {"Moscow", "AnnArbor", "TelAviv"}
    assert len(tracks("development")) >= 3 and len(tracks("evaluation")) >= 2


def test_interrupted_and_resumed_equals_uninterrupted(tiny_root: Path, tmp_path: Path):
    root = tmp_path / "resumed"
    with pytest.raises(GenerationInterrupted, match="stopped after 3 of"):
        generate("tiny", root, seed=0, workers=1, stop_after_runs=3)
    assert not (root / "manifest.json").exists()
    # a run killed half-way leaves a partial folder behind; it must be redone, not trusted
    specs = plan_runs(preset("tiny"), 0)
    junk = root / ".staging" / "runs" / f"{specs[5].key}.partial"
    junk.mkdir(parents=True)
    (junk / "scenes.jsonl").write_text("garbage\n")
    generate("tiny", root, seed=0, workers=2)
    assert _files(root) == _files(tiny_root)
    assert not (root / ".staging").exists()


def test_other_seed_other_scenes_and_same_seed_same_bytes(tiny_root: Path, tmp_path: Path):
    p = preset("tiny")
    spec0 = plan_runs(p, 0)[0]
    staging = tmp_path / "staging"
    prepare_district(spec0.track, spec0.district, 0, staging)
    again = execute_run(spec0, p, staging)
    run_dir = staging / "runs" / spec0.key
    ids = sorted(f.stem for f in (run_dir / "scenes").glob("*.pb"))
    assert again["scenes"] == len(ids) > 0
    for sid in ids:  # the same run again reproduces the published scene bytes
        published = next(tiny_root.glob(f"train_pb/*/{sid}.pb"))
        assert (run_dir / "scenes" / f"{sid}.pb").read_bytes() == published.read_bytes()
    other = RunSpec(spec0.split, spec0.track, spec0.precipitation, spec0.district, spec0.index,
                    derive_seed(1, "run", spec0.key), spec0.record_s)
    staging_other = tmp_path / "other"
    shutil.copytree(staging / "cities", staging_other / "cities")
    execute_run(other, p, staging_other)

    def egos(folder: Path) -> set[tuple[float, float]]:
        scenes = [pb.Scene.FromString(f.read_bytes()) for f in folder.glob("*.pb")]
        return {(s.past_ego_track[-1].position.x, s.past_ego_track[-1].position.y) for s in scenes}

    other_egos = egos(staging_other / "runs" / other.key / "scenes")
    assert other_egos and other_egos != egos(run_dir / "scenes")


def test_folder_of_another_seed_is_refused(tiny_root: Path):
    with pytest.raises(BenchmarkError, match="already holds preset 'tiny' seed 0; asked for preset 'tiny' seed 5"):
        generate("tiny", tiny_root, seed=5)


def test_unknown_preset():
    with pytest.raises(BenchmarkError, match="unknown preset 'huge'; known: tiny, small, default, large"):
        generate("huge", "/nonexistent")


def test_data_layer_reads_every_scene_and_request(tiny_root: Path):
    from benchmark.data.summary import summarize

    manifest = json.loads((tiny_root / "manifest.json").read_text())
    summary = summarize(tiny_root, workers=1)
    for folder in summary.folders:
        assert folder.scenes == folder.usable_scenes == manifest["splits"][folder.folder]["scenes"]
        assert folder.requests == manifest["splits"][folder.folder]["requests"]
        assert not folder.skipped
    splits = {s.split: s for s in summary.splits}
    for name, split in (("dev", "development"), ("eval", "evaluation")):
        by = manifest["splits"][split]["by_track_precipitation"]
        moscow = sum(v["requests"] for k, v in by.items() if k.startswith("Moscow/"))
        assert splits[f"{name}_in"].requests == moscow > 0
        assert splits[f"{name}_shifted"].ood_requests == splits[f"{name}_shifted"].requests == sum(
            v["requests"] for v in by.values()) - moscow > 0


def test_ensure_benchmark_reuses_a_finished_folder(tiny_root: Path):
    from benchmark.world import ensure_benchmark

    before = (tiny_root / "manifest.json").stat().st_mtime_ns
    assert ensure_benchmark("tiny", root=tiny_root, progress=False) == tiny_root
    assert (tiny_root / "manifest.json").stat().st_mtime_ns == before


def test_a_second_generation_of_one_folder_waits_for_the_first(tmp_path: Path, caplog):
    import subprocess
    import sys
    import time

    from benchmark.world.generate import LOCK_FILE

    root = tmp_path / "bench"
    root.mkdir()
    # another process holds the folder's lock for two seconds
    holder = subprocess.Popen([sys.executable, "-c", (
        "import fcntl, sys, time\n"
        f"f = open({str(root / LOCK_FILE)!r}, 'a+'); fcntl.flock(f, fcntl.LOCK_EX)\n"
        "f.write('process 4242'); f.flush(); print('locked', flush=True); time.sleep(2)\n")],
        stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "locked"
    started = time.perf_counter()
    with caplog.at_level("WARNING"), pytest.raises(GenerationInterrupted):
        generate("tiny", root, seed=0, workers=1, stop_after_runs=0)
    holder.wait()
    assert time.perf_counter() - started >= 1.5
    assert "is being generated by process 4242; waiting for it to finish" in caplog.text


def test_one_split_alone_has_the_bytes_of_that_split_of_the_full_generation(tiny_root: Path, tmp_path: Path):
    root = generate_split("tiny", tmp_path / "eval-only", "evaluation", seed=0, workers=2)
    alone = _files(root, ("evaluation",))
    full = _files(tiny_root, ("evaluation",))
    assert alone == full and len(full) > 2
    assert sorted(p.name for p in root.iterdir() if not p.name.startswith(".")) == ["evaluation_pb",
                                                                                    "evaluation_tags.txt"]
    with pytest.raises(BenchmarkError, match="unknown split 'eval'"):
        generate_split("tiny", tmp_path / "x", "eval")


def test_a_failed_or_interrupted_batch_of_runs_does_not_wait_for_the_runs_still_going():
    import multiprocessing
    import time

    from benchmark.world.generate import _run_all

    def stop(_):
        raise KeyboardInterrupt  # what SIGTERM or Ctrl-C raises while the runs go on

    started = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        _run_all([(time.sleep, (120,)), (abs, (1,))], 2, stop)  # a long run, and one that ends at once
    assert time.monotonic() - started < 60  # the 120 s run was stopped, not waited for
    time.sleep(0.5)
    assert not multiprocessing.active_children()


def test_a_failed_run_stops_the_others_without_a_thread_traceback():
    """In a process of its own: pytest would catch what a thread of the pool prints."""
    import subprocess
    import sys

    # more runs than the pool queues for its workers: some still wait when the error comes
    code = ("import time\nfrom benchmark.world.generate import _run_all\n"
            "if __name__ == '__main__':\n"
            "    try:\n"
            "        _run_all([(time.sleep, (120,)), (int, ('x',)), *[(time.sleep, (120,))] * 8], 2, lambda _: None)\n"
            "    except ValueError as error:\n"
            "        print('raised', error)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and "raised invalid literal" in run.stdout, run.stderr
    assert "Traceback" not in run.stderr and "InvalidStateError" not in run.stderr, run.stderr
