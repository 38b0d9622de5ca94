"""The leak audit: shortcuts planted in a dataset are found there and gone from its public copy."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmark.challenge import prepare_challenge
from benchmark.challenge.anonymize import SceneMotion, move_scene
from benchmark.challenge.audit import CONTENT, METADATA, audit_leaks, lane_orientation
from benchmark.data import ground_truth_for, scene_to_arrays, write_dataset_split
from synthetic_scenes import random_scene
from benchmark.errors import BenchmarkError
from benchmark.formats import load_ground_truth, shifts_pb2

ROOT = Path(__file__).resolve().parents[2]
MOSCOW, ANN_ARBOR, NO_PRECIPITATION, RAIN = 1, 4, 1, 2
# on the original these name the shifted scenes (planted below); on the public copy none may
PLANTED = ("tag:track", "tag:precipitation", "coordinates", "scene id", "file order", "shard", "write order",
           "track id", "pedestrian ids", "light section ids")


def _plant(scene: shifts_pb2.Scene) -> shifts_pb2.Scene:
    """A shifted scene as a careless copy shows it: 20 km away, and numbered from other ranges."""
    out = move_scene(scene, SceneMotion(0.0, (0.0, 0.0), (20_000.0, 0.0)))
    for step in [*out.past_vehicle_tracks, *out.future_vehicle_tracks, *out.past_pedestrian_tracks,
                 *out.future_pedestrian_tracks]:
        for track in step.tracks:
            track.track_id += 500
    for request in out.prediction_requests:
        request.track_id += 500
    for lane in out.path_graph.lanes:
        for f in ("left_section_id", "main_section_id", "right_section_id"):
            if getattr(lane.traffic_light_section_ids, f):
                setattr(lane.traffic_light_section_ids, f, getattr(lane.traffic_light_section_ids, f) + 300)
    sections = [s for step in out.traffic_lights for s in step.sections]
    for s in sections + [s for c in out.path_graph.crosswalks for r in c.control_rules for s in r.sections]:
        s.id += 300
    return out


@pytest.fixture(scope="module")
def leaky(tmp_path_factory) -> Path:
    """Train (Moscow) and an evaluation folder whose ids, order, shards, mtimes, coordinates, track ids and
    section ids all follow the city."""
    root = tmp_path_factory.mktemp("leaky")
    rng = np.random.default_rng(0)

    def scene(sid: str, shifted: bool) -> shifts_pb2.Scene:
        tags = {"track": ANN_ARBOR if shifted else MOSCOW, "precipitation": RAIN if shifted else NO_PRECIPITATION,
                "day_time": 3, "season": 3}
        s = random_scene(rng, sid, n_vehicles=3, n_pedestrians=2, n_lanes=5, n_crosswalks=1, n_roads=1, tags=tags)
        return _plant(s) if shifted else s

    write_dataset_split(root, "train", [scene(f"t{i:03d}", False) for i in range(20)])
    write_dataset_split(root, "evaluation", [scene(f"{'a' if i >= 20 else 'm'}{i:03d}", i >= 20) for i in range(40)],
                        shard_size=20)
    for i, path in enumerate(sorted((root / "evaluation_pb").rglob("*.pb"))):
        os.utime(path, ns=(10**9 * (i + 1),) * 2)  # written in city order
    return root


def _auc(audit) -> dict[str, float]:
    return {s.name: s.auc for s in audit.shortcuts}


def test_planted_shortcuts_are_found_and_the_public_copy_has_none(leaky, tmp_path):
    original = audit_leaks(leaky, ground_truth_for(leaky, "eval", cache=False, workers=1), leaky,
                           folder="evaluation", n_permutations=500)
    assert (original.n_scenes, original.n_shifted_scenes) == (40, 20)
    auc = _auc(original)
    for name in PLANTED:
        assert abs(auc[name] - 0.5) >= 0.45, name
    assert {s.name for s in original.leaks()} >= set(PLANTED)
    assert [s.kind for s in original.shortcuts] == sorted((s.kind for s in original.shortcuts),
                                                          key=[METADATA, CONTENT].index)

    prepare_challenge(leaky, tmp_path / "public", tmp_path / "gt.npz", seed=1, shard_size=20)
    public = audit_leaks(tmp_path / "public", load_ground_truth(tmp_path / "gt.npz"), leaky, n_permutations=500)
    assert public.folder == "evaluation" and public.n_scenes == 40 and public.n_requests > 0
    for s in public.shortcuts:
        if s.kind == METADATA:  # 20 against 20 scenes: chance alone has a standard deviation near 0.09
            assert abs(s.auc - 0.5) <= 0.3, (s.name, s.auc)
    assert _auc(public)["tag:track"] == _auc(public)["trajectory tags"] == 0.5  # one value for every scene
    assert public.to_json_dict()["schema_version"] == 1


def test_chance_band_holds_a_random_shortcut(leaky):
    gt = ground_truth_for(leaky, "eval", cache=False, workers=1)
    audit = audit_leaks(leaky, gt, leaky, folder="evaluation", n_permutations=2000, seed=3)
    constant = next(s for s in audit.shortcuts if s.name == "tag:season")  # day_time and season never vary here
    assert constant.auc == constant.chance_low == constant.chance_high == 0.5 and constant.within_chance
    band = next(s for s in audit.shortcuts if s.name == "file size")
    assert 0.2 < band.chance_low < 0.5 < band.chance_high < 0.8  # 20 against 20 scenes


def test_lane_orientation_is_the_direction_modulo_a_quarter_turn():
    def orientation(*lanes):
        scene = random_scene(np.random.default_rng(0), "s", n_vehicles=0, n_pedestrians=0, n_lanes=0,
                             n_crosswalks=0, n_roads=0)
        for points in lanes:
            lane = scene.path_graph.lanes.add()
            for x, y in points:
                lane.centers.add(x=10_000.0 + x, y=20_000.0 + y)
        return lane_orientation(scene_to_arrays(scene))

    c30, s30 = math.cos(math.pi / 6), math.sin(math.pi / 6)
    assert orientation([(0, 0), (10 * c30, 10 * s30)]) == pytest.approx(math.pi / 6)
    assert orientation([(0, 0), (10 * c30, 10 * s30)], [(50, 0), (50 - s30, c30)]) == pytest.approx(math.pi / 6)
    assert orientation([(0, 0), (0, 5), (-5, 5)]) == pytest.approx(0.0, abs=1e-12)  # two lanes of a grid
    assert math.isnan(orientation())


def test_audit_refuses_a_ground_truth_of_another_copy(leaky, tmp_path):
    prepare_challenge(leaky, tmp_path / "public", tmp_path / "gt.npz", seed=1)
    original = ground_truth_for(leaky, "eval", cache=False, workers=1)
    with pytest.raises(BenchmarkError, match=r"request\(s\) of the ground truth are not requested in .*evaluation_pb"):
        audit_leaks(tmp_path / "public", original, leaky)
    with pytest.raises(BenchmarkError, match="needs both shifted and in-distribution requests"):
        audit_leaks(leaky, ground_truth_for(leaky, "eval_in", cache=False, workers=1), leaky, folder="evaluation")


def test_audit_command(leaky, tmp_path):
    env = {**os.environ, "COLUMNS": "200", "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}

    def bench(*args):
        return subprocess.run([sys.executable, "-m", "benchmark", *args], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=300)

    (tmp_path / "private").mkdir()  # an output's folder must exist (a missing one is refused in one line)
    out = bench("challenge", "prepare", str(leaky), "--out", "public", "-g", "private/gt.npz", "--seed", "4")
    assert out.returncode == 0, out.stderr
    assert "keep it private" in out.stdout
    out = bench("challenge", "audit", "public", "-g", "private/gt.npz", "--reference", str(leaky),
                "--permutations", "200", "--json", "private/audit.json")
    assert out.returncode == 0, out.stderr
    assert "coordinates" in out.stdout and "lane speed limit" in out.stdout
    assert (tmp_path / "private" / "audit.json").is_file()
    out = bench("challenge", "prepare", str(leaky), "--out", "again", "-g", "gt2.npz", "--keep-tag", "track")
    assert out.returncode == 2 and out.stderr.startswith("error: cannot keep track in the public tags")


def test_the_tiny_benchmark_names_its_shift_and_its_public_copies_do_not(tiny_root, tmp_path):
    """The simulated world's own shortcuts: the tags, and the coordinates (the in-distribution scenes of dev
    and eval are cut from the training districts, so they lie where the training scenes lie; the shifted
    cities' districts lie elsewhere in the same square). Public copies of eval and dev (four keys each) keep
    none: tags give exactly 0.5, every other metadata shortcut averages near it (10 and 20 scenes a copy)."""
    root = shutil.copytree(tiny_root, tmp_path / "bench")
    public: dict[str, list[float]] = {}
    for split, folder in (("eval", "evaluation"), ("dev", "development")):
        original = _auc(audit_leaks(root, ground_truth_for(root, split), root, folder=folder, n_permutations=500))
        assert original["tag:track"] == 1.0 and original["coordinates"] >= 0.95, split
        for seed in range(4):
            out = tmp_path / f"{split}-{seed}"
            prepare_challenge(root, out / "public", out / "gt.npz", split=split, seed=seed)
            audit = audit_leaks(out / "public", load_ground_truth(out / "gt.npz"), root, n_permutations=500)
            for s in audit.shortcuts:
                if s.kind == METADATA:
                    public.setdefault(s.name, []).append(s.auc)
    for name, values in public.items():
        if name.startswith("tag:") or name == "trajectory tags":
            assert values == [0.5] * 8, name
        else:
            assert abs(np.mean(values) - 0.5) <= 0.2, (name, values)
