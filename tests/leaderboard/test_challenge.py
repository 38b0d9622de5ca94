"""The challenge workflow: public scenes without futures or anything naming their shift, private ground truth,
identical scores."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from benchmark.challenge import FUTURE_FIELDS, challenge_key, prepare_challenge
from benchmark.challenge import anonymize
from benchmark.challenge.anonymize import (
    FRAME_TOLERANCE_M, PLACEMENT_RANGE_M, ROTATION_DRAWS, anonymize_scene, frame_deviation, public_scene_id,
)
from benchmark.data import (
    SceneReader, ground_truth_for, open_split, read_scene, scene_to_arrays, write_dataset_split,
)
from benchmark.data.arrays import NOW, PAST_STEPS
from benchmark.data.lights import crosswalk_availability, lane_availability
from synthetic_scenes import random_scene
from benchmark.errors import BenchmarkError
from benchmark.evaluate import evaluate
from benchmark.formats import GroundTruth, Submission, load_ground_truth, save_submission
from benchmark.formats.types import HORIZON_STEPS, STEP_S
from benchmark.leaderboard import LeaderboardConfig, leaderboard

MOSCOW, ANN_ARBOR, NO_PRECIPITATION, RAIN = 1, 4, 1, 2


@pytest.fixture
def dataset(tmp_path: Path) -> Path:
    rng = np.random.default_rng(3)
    scenes = [random_scene(rng, f"scene-{i:03d}", n_vehicles=4, n_pedestrians=1, n_lanes=4, n_crosswalks=1,
                           n_roads=1, tags={"track": ANN_ARBOR if i % 3 == 0 else MOSCOW, "day_time": 3, "season": 3,
                                            "precipitation": RAIN if i % 3 == 0 else NO_PRECIPITATION})
              for i in range(12)]
    write_dataset_split(tmp_path / "full", "evaluation", scenes, shard_size=5)
    return tmp_path / "full"


def _key(gt: GroundTruth) -> bytes:
    return bytes.fromhex(gt.metadata["challenge"]["key"])


def _original_scenes(root: Path) -> list:
    return [read_scene(p) for p in sorted((root / "evaluation_pb").rglob("*.pb"))]


def _public_keys(root: Path, key: bytes) -> dict[tuple[str, int], tuple[str, int]]:
    """(original scene id, track id) -> its public key, for every vehicle track of every scene of ``root``."""
    out = {}
    for scene in _original_scenes(root):
        _, vehicles, _ = anonymize_scene(scene, key)
        out.update({(scene.id, t): (public_scene_id(key, scene.id), p) for t, p in vehicles.items()})
    return out


def constant_velocity(root: Path, keep: set[tuple[str, int]] | None = None) -> Submission:
    """A participant's predictor: the last velocity held for 5 s, computed from the past only."""
    index = open_split(root, "eval", cache=False, workers=1)
    reader = SceneReader(index, raster_config=None)
    requests = [reader.request(i)[0] for i in range(index.n)]
    if keep is not None:
        requests = [r for r in requests if (r.scene_id, r.track_id) in keep]
    t = np.arange(1, HORIZON_STEPS + 1) * STEP_S
    trajectories = np.stack([np.asarray(r.velocity)[None, :] * t[:, None] for r in requests])[:, None]
    n = len(requests)
    return Submission(
        scene_id=np.array([r.scene_id for r in requests]), track_id=np.array([r.track_id for r in requests], np.int64),
        trajectories=trajectories.astype(np.float32), weights=np.ones((n, 1), np.float32),
        uncertainty=np.array([r.speed for r in requests], np.float32), mode_mask=np.ones((n, 1), bool),
    )


def _renamed(sub: Submission, keys: dict[tuple[str, int], tuple[str, int]]) -> Submission:
    new = [keys[(s, int(t))] for s, t in zip(sub.scene_id.tolist(), sub.track_id)]
    return Submission(scene_id=np.array([s for s, _ in new]), track_id=np.array([t for _, t in new], np.int64),
                      trajectories=sub.trajectories, weights=sub.weights, uncertainty=sub.uncertainty,
                      mode_mask=sub.mode_mask)


def _numbers(doc, prefix: str = "") -> dict[str, float | None]:
    """Every number (or null) of a JSON document, by its path."""
    if isinstance(doc, dict):
        return {k: v for key, value in doc.items() for k, v in _numbers(value, f"{prefix}.{key}").items()}
    if isinstance(doc, list):
        return {k: v for i, value in enumerate(doc) for k, v in _numbers(value, f"{prefix}[{i}]").items()}
    return {prefix: float(doc)} if isinstance(doc, (int, float)) and not isinstance(doc, bool) else (
        {prefix: None} if doc is None else {})


def _assert_close(a: dict[str, float | None], b: dict[str, float | None], rel: float, what: str = "") -> None:
    assert a.keys() == b.keys() and [k for k in a if a[k] is None] == [k for k in b if b[k] is None], what
    for name, value in a.items():
        if value is not None:
            assert b[name] == pytest.approx(value, rel=rel, abs=rel * 1e-3), (what, name)


def _figures(sub: Submission, gt: GroundTruth) -> dict[str, float | None]:
    """Every number of the scored subsets (no bootstrap: rows in another order would resample otherwise)."""
    return _numbers(evaluate(sub, gt, n_resamples=0).to_json_dict()["subsets"])


def test_public_copy_holds_no_future_tag_or_original_name(dataset, tmp_path):
    summary = prepare_challenge(dataset, tmp_path / "public", tmp_path / "private" / "gt.npz", seed=5, shard_size=5)
    gt = load_ground_truth(tmp_path / "private" / "gt.npz")
    key = _key(gt)
    assert summary.n_requests == gt.n > 0 and summary.n_scenes == 12
    public = tmp_path / "public"
    files = sorted(public.rglob("*.pb"))
    ids = sorted(public_scene_id(key, f"scene-{i:03d}") for i in range(12))
    assert [p.relative_to(public).as_posix() for p in files] == [f"evaluation_pb/{i // 5:03d}/{sid}.pb"
                                                                for i, sid in enumerate(ids)]
    assert [p.stat().st_mtime_ns for p in files] == sorted(p.stat().st_mtime_ns for p in files)  # written in order
    assert (public / "evaluation_tags.txt").read_text().splitlines() == ["{}"] * 12
    published = set()
    for path in files:
        scene = read_scene(path)
        assert scene.id == path.stem and not scene.HasField("scene_tags")
        assert all(len(getattr(scene, name)) == 0 for name in FUTURE_FIELDS)
        assert all(len(r.trajectory_tags) == 0 for r in scene.prediction_requests)
        published |= {(scene.id, r.track_id) for r in scene.prediction_requests}
    assert published == set(zip(gt.scene_id.tolist(), gt.track_id.tolist()))
    everything = b"".join(p.read_bytes() for p in public.rglob("*") if p.is_file())
    assert b"scene-0" not in everything and key not in everything and key.hex().encode() not in everything
    # the private side keeps every tag, for the per-tag report
    assert set(gt.tags["track"].tolist()) == {"Moscow", "AnnArbor"} and "kMoveLeft" in gt.tags
    assert gt.is_ood.tolist() == (gt.tags["track"] == "AnnArbor").tolist()
    assert gt.metadata["challenge"]["seed"] == 5 and gt.metadata["split"] == "eval"


def test_the_key_decides_the_copy(dataset, tmp_path):
    def copy(name: str, seed: int | None) -> dict[str, bytes]:
        prepare_challenge(dataset, tmp_path / name, tmp_path / f"{name}.npz", seed=seed)
        return {p.relative_to(tmp_path / name).as_posix(): p.read_bytes() for p in (tmp_path / name).rglob("*")
                if p.is_file()}

    first, again, other, unseeded = copy("a", 7), copy("b", 7), copy("c", 8), copy("d", None)
    assert first == again
    scenes = {name for name in first if name.endswith(".pb")}
    assert not scenes & set(other) and not scenes & set(unseeded)
    assert len(load_ground_truth(tmp_path / "d.npz").metadata["challenge"]["key"]) == 64
    assert challenge_key(7, "eval") == challenge_key(7, "eval") != challenge_key(7, "dev")  # a key per split


def test_an_anonymized_scene_is_a_rigid_motion_with_consistent_ids():
    scene = random_scene(np.random.default_rng(11), "s", n_vehicles=10, n_pedestrians=3, n_lanes=8, n_crosswalks=3)
    moved, vehicles, motion = anonymize_scene(scene, b"k" * 32, check_tracks=[10, 17])
    a, b = scene_to_arrays(scene), scene_to_arrays(moved)
    assert abs(motion.theta) > 0 and b.scene_id == public_scene_id(b"k" * 32, "s")
    np.testing.assert_allclose(b.ego.position[0, NOW], motion.target, atol=1e-9)
    assert all(PLACEMENT_RANGE_M[0] <= x <= PLACEMENT_RANGE_M[1] for x in motion.target)
    for kind in ("vehicles", "pedestrians", "ego"):
        ta, tb = getattr(a, kind), getattr(b, kind)
        assert not set(ta.ids.tolist()) & set(tb.ids.tolist()) or kind == "ego"
        # renumbering keeps no order of ids: match the tracks by their positions in each step's list
        rows = [int(np.flatnonzero((tb.order == ta.order[i]).all(axis=1) & (tb.valid == ta.valid[i]).all(axis=1))[0])
                for i in range(ta.ids.shape[0])]
        for i, j in enumerate(rows):
            on = ta.valid[i]
            np.testing.assert_allclose(tb.position[j][on], motion.move_points(ta.position[i][on]), atol=1e-9)
            np.testing.assert_allclose(tb.velocity[j][on], motion.turn_vectors(ta.velocity[i][on]), atol=1e-9)
            turned = tb.yaw[j][on] - ta.yaw[i][on] - motion.theta
            np.testing.assert_allclose(turned, turned[0], atol=1e-9)  # the same whole turns at every step
            assert abs(turned[0] / (2 * math.pi) - round(turned[0] / (2 * math.pi))) < 1e-9
            if kind != "pedestrians":
                assert -math.pi <= tb.yaw[j][on][0] < math.pi
    for name in ("lanes", "crosswalks", "roads"):
        np.testing.assert_allclose(getattr(b, name).values, motion.move_points(getattr(a, name).values), atol=1e-9)
    assert [vehicles[r] for r in a.request_track_ids.tolist()] == b.request_track_ids.tolist()
    sections_a = set(a.lane_sections.ravel().tolist()) - {0}
    assert sections_a and not sections_a & set(b.lane_sections.ravel().tolist())
    for step in range(PAST_STEPS):  # renumbered sections still rule the same lanes and crosswalks
        np.testing.assert_array_equal(lane_availability(a.lane_sections, a.lights.row(step)),
                                      lane_availability(b.lane_sections, b.lights.row(step)))
        np.testing.assert_array_equal(crosswalk_availability(a, a.lights.row(step)),
                                      crosswalk_availability(b, b.lights.row(step)))


def test_a_frame_the_motion_would_flip_gets_another_turn_then_none(monkeypatch):
    scene = random_scene(np.random.default_rng(4), "s", n_vehicles=3, n_lanes=2)
    calls = []

    def flips(original, moved, tracks, limit):
        calls.append(1)
        return 1.0 if len(calls) <= limit else 0.0

    monkeypatch.setattr(anonymize, "frame_deviation", lambda *a: flips(*a, limit=2))
    _, _, motion = anonymize_scene(scene, b"k" * 32, check_tracks=[10])
    assert len(calls) == 3 and motion.theta != 0.0
    calls.clear()
    monkeypatch.setattr(anonymize, "frame_deviation", lambda *a: flips(*a, limit=ROTATION_DRAWS))
    _, _, motion = anonymize_scene(scene, b"k" * 32, check_tracks=[10])
    assert len(calls) == ROTATION_DRAWS + 1 and motion.theta == 0.0  # translation alone
    monkeypatch.setattr(anonymize, "frame_deviation", lambda *a: 1.0)
    with pytest.raises(BenchmarkError, match=r"scene s: moving it changes an agent frame by 1 "):
        anonymize_scene(scene, b"k" * 32, check_tracks=[10])


def test_agent_frames_and_the_ground_truth_survive_the_motion(dataset, tmp_path):
    prepare_challenge(dataset, tmp_path / "public", tmp_path / "gt.npz", seed=2)
    private = load_ground_truth(tmp_path / "gt.npz")
    key = _key(private)
    reader = SceneReader(open_split(tmp_path / "public", "eval", cache=False, workers=1), raster_config=None)
    seen = {(r.scene_id, r.track_id): r for r in (reader.request(i)[0] for i in range(reader.index.n))}
    full = {}
    for scene in _original_scenes(dataset):
        moved, vehicles, _ = anonymize_scene(scene, key)
        scored = [t for t in vehicles if (moved.id, vehicles[t]) in seen]
        assert frame_deviation(scene_to_arrays(scene), scene_to_arrays(moved), {t: vehicles[t] for t in scored}
                               ) <= 1e-9
        full[moved.id] = moved
    # the futures moved with the scene give the private ground truth again: the agent frame did not move
    write_dataset_split(tmp_path / "moved", "evaluation", [full[k] for k in sorted(full)])
    again = ground_truth_for(tmp_path / "moved", "eval", cache=False, workers=1)
    row = {k: i for i, k in enumerate(zip(again.scene_id.tolist(), again.track_id.tolist()))}
    rows = [row[k] for k in zip(private.scene_id.tolist(), private.track_id.tolist())]
    assert np.abs(again.trajectory[rows] - private.trajectory).max() <= 1e-9 < FRAME_TOLERANCE_M
    assert again.is_ood[rows].tolist() == private.is_ood.tolist()
    # one submission scores the same against the original ground truth and the public copy's (exactly: it is
    # computed from the original scenes), and against the moved futures' within float rounding
    keys = _public_keys(dataset, key)
    back = {v: k for k, v in keys.items()}
    original = ground_truth_for(dataset, "eval", cache=False, workers=1)
    scored = [back[k] for k in zip(private.scene_id.tolist(), private.track_id.tolist())]
    sub = constant_velocity(dataset, keep=set(scored))
    at = {k: i for i, k in enumerate(zip(original.scene_id.tolist(), original.track_id.tolist()))}
    keep = [at[k] for k in scored]  # the private file's order, so that every sum adds in the same order
    original = GroundTruth(original.scene_id[keep], original.track_id[keep], original.trajectory[keep],
                           original.is_ood[keep])
    on_original, on_private = _figures(sub, original), _figures(_renamed(sub, keys), private)
    assert on_original == on_private
    on_moved = _figures(_renamed(sub, keys), GroundTruth(again.scene_id[rows], again.track_id[rows],
                                                          again.trajectory[rows], again.is_ood[rows]))
    _assert_close(on_private, on_moved, rel=1e-9)


def test_submission_from_public_scenes_scores_as_from_full_scenes(dataset, tmp_path):
    prepare_challenge(dataset, tmp_path / "public", tmp_path / "gt.npz")
    gt = load_ground_truth(tmp_path / "gt.npz")
    keys = _public_keys(dataset, _key(gt))
    back = {v: k for k, v in keys.items()}
    public = constant_velocity(tmp_path / "public")
    full = constant_velocity(dataset, keep={back[k] for k in zip(gt.scene_id.tolist(), gt.track_id.tolist())})
    save_submission(public, tmp_path / "subs" / "public.npz")
    save_submission(_renamed(full, keys), tmp_path / "subs" / "full.npz")
    board = leaderboard([tmp_path / "subs"], ground_truth=tmp_path / "gt.npz",
                        config=LeaderboardConfig(n_resamples=50), cache_dir=None)
    for subset, table in board.to_json_dict()["tables"].items():  # JSON form: NaN (undefined) as None
        a, b = (_numbers(row["cells"]) for row in table["rows"])
        _assert_close(a, b, rel=1e-6, what=subset)  # float32 predictions: a frame's rounding can move their last bit
        assert not board.tables[subset].rows[1].versus_leader.significant
    assert board.tables["shifted"].n_requests > 0 and board.tables["in_distribution"].n_requests > 0


def test_refuses_unsafe_destinations_and_revealing_options(dataset, tmp_path):
    with pytest.raises(BenchmarkError, match="would be published inside"):
        prepare_challenge(dataset, tmp_path / "public", tmp_path / "public" / "gt.npz")
    with pytest.raises(BenchmarkError, match=r"ground truth of a challenge must be \.npz .*gt\.pb"):
        prepare_challenge(dataset, tmp_path / "public", tmp_path / "gt.pb")
    with pytest.raises(BenchmarkError, match="cannot keep track, precipitation in the public tags"):
        prepare_challenge(dataset, tmp_path / "public", tmp_path / "gt.npz", keep_tags=["precipitation", "track"])
    with pytest.raises(BenchmarkError, match=r"unknown scene tag\(s\) weather to keep; known: day_time"):
        prepare_challenge(dataset, tmp_path / "public", tmp_path / "gt.npz", keep_tags=["weather"])
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "x").write_text("x")
    with pytest.raises(BenchmarkError, match="is not empty"):
        prepare_challenge(dataset, tmp_path / "busy", tmp_path / "gt.npz")
    assert not (tmp_path / "public").exists() and not (tmp_path / "gt.npz").exists()


def test_kept_tags_stay_in_the_scenes_and_the_tags_file(dataset, tmp_path):
    prepare_challenge(dataset, tmp_path / "public", tmp_path / "gt.npz", keep_tags=["day_time"])
    lines = (tmp_path / "public" / "evaluation_tags.txt").read_text().splitlines()
    assert lines == ['{"day_time": "kAfternoon"}'] * 12
    scene = read_scene(next((tmp_path / "public").rglob("*.pb")))
    assert scene.scene_tags.day_time == 3 and scene.scene_tags.track == 0 and scene.scene_tags.season == 0


def test_rasters_of_the_public_copy_differ_only_in_the_raw_yaw(dataset, tmp_path):
    pytest.importorskip("cv2", reason="the rasters need the render extra")
    from benchmark.data import CHANNELS, RasterConfig

    prepare_challenge(dataset, tmp_path / "public", tmp_path / "gt.npz", seed=3)
    keys = _public_keys(dataset, _key(load_ground_truth(tmp_path / "gt.npz")))
    public = SceneReader(open_split(tmp_path / "public", "eval", cache=False, workers=1), RasterConfig())
    full = SceneReader(open_split(dataset, "eval", cache=False, workers=1), RasterConfig())
    row = {keys[(str(s), int(t))]: i for i, (s, t) in enumerate(zip(full.index.request_scene_id, full.index.track_id))}
    yaw = CHANNELS.index("vehicle_yaw")
    changed = total = 0
    for i in range(public.index.n):
        a = public.item(i)
        b = full.item(row[(a["scene_id"], a["track_id"])])
        # the official float32 arithmetic rounds agent-frame vectors to the float32 spacing of the map
        # coordinates, which the copy moves: up to 2e-3 at 2e4 m
        differ = ~np.isclose(a["raster"], b["raster"], atol=4e-3)
        assert differ[yaw].any() or not b["raster"][yaw].any()  # the raw global yaw turns with the scene
        differ[yaw] = False
        changed, total = changed + int(differ.sum()), total + differ.size
    assert changed <= 1e-4 * total  # a boundary pixel where rounding lands a point on the other side
