"""The baselines on a real (tiny) dataset folder: the data layer reads it, formats writes the submission."""

import numpy as np
import pytest
from typer.testing import CliRunner

from baselines.run import open_split, predict_checkpoint, run_baseline
from benchmark.data import ground_truth_for, write_dataset_split
from synthetic_scenes import random_scene
from benchmark.errors import BenchmarkError
from benchmark.formats import load_submission

MOSCOW, SKOLKOVO, ANN_ARBOR, DRY = 1, 2, 4, 1


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("dataset")
    rng = np.random.default_rng(3)

    def scenes(prefix, tracks):
        return [random_scene(rng, f"{prefix}{i}", n_vehicles=4, n_lanes=6, n_pedestrians=1,
                             tags={"track": t, "precipitation": DRY, "day_time": 3, "season": 3})
                for i, t in enumerate(tracks)]

    write_dataset_split(root, "train", scenes("t", [MOSCOW] * 6))
    write_dataset_split(root, "development", scenes("d", [MOSCOW, MOSCOW, SKOLKOVO, SKOLKOVO]))
    write_dataset_split(root, "evaluation", scenes("e", [MOSCOW, MOSCOW, ANN_ARBOR, ANN_ARBOR]))
    return root


def test_constant_velocity_writes_a_valid_submission_of_the_eval_split(root, tmp_path):
    out = tmp_path / "cv.npz"
    result = run_baseline("constant_velocity", data_dir=root, out=out, pb=True, runs_dir=tmp_path / "runs")
    gt = ground_truth_for(root, "eval")
    for path in (out, out.with_suffix(".pb")):
        sub = load_submission(path)
        assert sub.n == gt.n
        assert sorted(zip(sub.scene_id, sub.track_id)) == sorted(zip(gt.scene_id, gt.track_id))
        np.testing.assert_allclose(sub.trajectories, result.eval.submission.trajectories)
    assert load_submission(out).metadata["method"] == "constant_velocity"
    assert set(result.eval.submission.is_ood) == {False, True}
    np.testing.assert_allclose(result.eval.ground_truth, gt.trajectory, atol=1e-4)  # same requests, same order
    assert {"cnll_in", "cnll_shifted"} <= set(result.eval_metrics)


@pytest.mark.slow
def test_bench_run_baseline_then_predict(root, tmp_path):
    from benchmark.cli import _register_commands, app

    _register_commands()
    runner = CliRunner()
    out = tmp_path / "cnn.npz"
    args = ["run-baseline", "cnn", "--preset", "tiny", "--data", str(root), "--out", str(out),
            "--runs-dir", str(tmp_path / "runs")]
    first = runner.invoke(app, args, env={"COLUMNS": "200"})
    assert first.exit_code == 0, first.output
    assert "trained into" in first.output and "requests/s" in first.output and "shifted" in first.output
    again = runner.invoke(app, args, env={"COLUMNS": "200"})
    assert again.exit_code == 0 and "reused the finished checkpoints" in again.output
    run_dir = next((tmp_path / "runs" / "cnn").iterdir())
    predicted = runner.invoke(app, ["predict", "cnn", "--checkpoint", str(run_dir), "--data", str(root),
                                    "--out", str(tmp_path / "p.npz")], env={"COLUMNS": "200"})
    assert predicted.exit_code == 0, predicted.output
    np.testing.assert_array_equal(load_submission(tmp_path / "p.npz").trajectories, load_submission(out).trajectories)
    again = predict_checkpoint("cnn", run_dir, data_dir=root, split="dev_shifted")
    assert again.prediction.submission.is_ood.all()


def test_missing_folder_and_unknown_split_are_named(root, tmp_path):
    with pytest.raises(BenchmarkError, match="missing/development_pb does not exist"):
        run_baseline("constant_velocity", data_dir=root / "missing", runs_dir=tmp_path)
    with pytest.raises(BenchmarkError, match="unknown split 'evaluaton'.*did you mean 'evaluation'"):
        open_split(root, "evaluaton")
