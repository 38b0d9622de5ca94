"""The challenge workflow: public scenes without futures, private ground truth, identical scores."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmark.data import SceneReader, open_split, read_scene, write_dataset_split
from benchmark.data.synthetic import random_scene
from benchmark.errors import BenchmarkError
from benchmark.formats import Submission, load_ground_truth, save_submission
from benchmark.formats.types import HORIZON_STEPS, STEP_S
from benchmark.challenge import FUTURE_FIELDS, prepare_challenge
from benchmark.leaderboard import LeaderboardConfig, leaderboard

MOSCOW, ANN_ARBOR, NO_PRECIPITATION = 1, 4, 1


@pytest.fixture
def dataset(tmp_path: Path) -> Path:
    rng = np.random.default_rng(3)
    scenes = [random_scene(rng, f"scene-{i:03d}", n_vehicles=4, n_pedestrians=1, n_lanes=4, n_crosswalks=0,
                           n_roads=1, tags={"track": ANN_ARBOR if i % 3 == 0 else MOSCOW,
                                            "precipitation": NO_PRECIPITATION, "day_time": 3, "season": 3})
              for i in range(12)]
    write_dataset_split(tmp_path / "full", "evaluation", scenes, shard_size=5)
    return tmp_path / "full"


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


def test_public_scenes_have_no_future_and_only_scored_requests(dataset, tmp_path):
    summary = prepare_challenge(dataset, tmp_path / "public", tmp_path / "private" / "gt.npz")
    gt = load_ground_truth(tmp_path / "private" / "gt.npz")
    assert summary.n_requests == gt.n > 0 and summary.n_scenes == 12
    full_files = sorted(p.relative_to(dataset) for p in dataset.rglob("*.pb"))
    public_files = sorted(p.relative_to(tmp_path / "public") for p in (tmp_path / "public").rglob("*.pb"))
    assert public_files == full_files  # same layout and names
    assert (tmp_path / "public" / "evaluation_tags.txt").read_bytes() == (dataset / "evaluation_tags.txt").read_bytes()
    published = set()
    for rel in public_files:
        scene = read_scene(tmp_path / "public" / rel)
        original = read_scene(dataset / rel)
        assert all(len(getattr(scene, name)) == 0 for name in FUTURE_FIELDS)
        assert len(original.future_vehicle_tracks) > 0
        assert scene.past_vehicle_tracks == original.past_vehicle_tracks and scene.path_graph == original.path_graph
        published |= {(scene.id, r.track_id) for r in scene.prediction_requests}
    assert published == set(zip(gt.scene_id.tolist(), gt.track_id.tolist()))
    assert not list((tmp_path / "public").rglob("*gt*"))


def test_submission_from_public_scenes_scores_as_from_full_scenes(dataset, tmp_path):
    prepare_challenge(dataset, tmp_path / "public", tmp_path / "gt.npz")
    gt = load_ground_truth(tmp_path / "gt.npz")
    public = constant_velocity(tmp_path / "public")
    full = constant_velocity(dataset, keep=set(zip(gt.scene_id.tolist(), gt.track_id.tolist())))
    save_submission(public, tmp_path / "subs" / "public.npz")
    save_submission(full, tmp_path / "subs" / "full.npz")
    board = leaderboard([tmp_path / "subs"], ground_truth=tmp_path / "gt.npz",
                        config=LeaderboardConfig(n_resamples=50), cache_dir=None)
    for subset, table in board.to_json_dict()["tables"].items():  # JSON form: NaN (undefined) as None
        a, b = (row["cells"] for row in table["rows"])
        assert a == b, subset
        assert not board.tables[subset].rows[1].versus_leader.significant
    assert board.tables["shifted"].n_requests > 0 and board.tables["in_distribution"].n_requests > 0


def test_refuses_to_publish_the_ground_truth(dataset, tmp_path):
    with pytest.raises(BenchmarkError, match="would be published inside"):
        prepare_challenge(dataset, tmp_path / "public", tmp_path / "public" / "gt.npz")
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "x").write_text("x")
    with pytest.raises(BenchmarkError, match="is not empty"):
        prepare_challenge(dataset, tmp_path / "busy", tmp_path / "gt.npz")
