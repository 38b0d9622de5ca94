"""Shipped reference weights: found only for their own run, used instead of training, predicting any folder."""

import os
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

import baselines.reference_weights as reference_weights
from baselines.reference_weights import content_digest, read_reference, save_reference
from baselines.run import open_split, predict_checkpoint, run_baseline, train_baseline
from benchmark.data import write_dataset_split
from benchmark.errors import BenchmarkError
from benchmark.formats import load_submission
from benchmark_scripts import load_script
from synthetic_scenes import random_scene

MOSCOW, SKOLKOVO, ANN_ARBOR, DRY = 1, 2, 4, 1


def _scenes(rng, prefix, tracks):
    return [random_scene(rng, f"{prefix}{i}", n_vehicles=4, n_lanes=6, n_pedestrians=1,
                         tags={"track": t, "precipitation": DRY, "day_time": 3, "season": 3})
            for i, t in enumerate(tracks)]


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("dataset")
    rng = np.random.default_rng(5)
    write_dataset_split(root, "train", _scenes(rng, "t", [MOSCOW] * 6))
    write_dataset_split(root, "development", _scenes(rng, "d", [MOSCOW, MOSCOW, SKOLKOVO, SKOLKOVO]))
    write_dataset_split(root, "evaluation", _scenes(rng, "e", [MOSCOW, MOSCOW, ANN_ARBOR, ANN_ARBOR]))
    return root


@pytest.fixture(scope="module")
def shipped(root, tmp_path_factory):
    """cnn tiny trained once on ``root`` and saved as its reference weights in a folder of their own."""
    weights = tmp_path_factory.mktemp("weights")
    trained = train_baseline("cnn", "tiny", data_dir=root, runs_dir=tmp_path_factory.mktemp("runs"), reference=False)
    save_reference(trained, content_digest(open_split(root, "train", raster=False).index), weights)
    return weights, trained


@pytest.fixture
def weights(shipped, monkeypatch):
    monkeypatch.setattr(reference_weights, "WEIGHTS_DIR", shipped[0])
    return shipped


def test_the_same_run_takes_the_reference_weights_and_predicts_as_the_trained_model(root, weights, tmp_path):
    _, trained = weights
    result = run_baseline("cnn", "tiny", data_dir=root, runs_dir=tmp_path / "runs", out=tmp_path / "cnn.npz")
    assert result.trained.reference is not None and result.trained.run_dir is None
    assert not (tmp_path / "runs").exists()  # nothing was trained
    assert result.trained.train_seconds == pytest.approx(trained.train_seconds)
    again = predict_checkpoint("cnn", trained.run_dir, data_dir=root, split="eval")
    np.testing.assert_array_equal(result.eval.submission.trajectories, again.prediction.submission.trajectories)
    assert load_submission(tmp_path / "cnn.npz").metadata["reference_weights"] == "cnn-tiny.pt"


def test_retrain_another_seed_or_other_epochs_train(root, weights, tmp_path):
    for kwargs in ({"reference": False}, {"seed": 1}, {"epochs": 1}):
        trained = train_baseline("cnn", "tiny", data_dir=root, runs_dir=tmp_path / str(kwargs), **kwargs)
        assert trained.reference is None and trained.run_dir is not None, kwargs


def test_other_training_data_trains_but_new_dates_on_the_same_files_do_not(root, weights, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(root, copy, ignore=shutil.ignore_patterns(".bench-cache"))
    for path in (copy / "train_pb").rglob("*.pb"):
        os.utime(path, (1e9, 1e9))
    assert train_baseline("cnn", "tiny", data_dir=copy, runs_dir=tmp_path / "a").reference is not None
    first = sorted((copy / "train_pb").rglob("*.pb"))[0]
    first.write_bytes(sorted((copy / "development_pb").rglob("*.pb"))[0].read_bytes())
    assert train_baseline("cnn", "tiny", data_dir=copy, runs_dir=tmp_path / "b").reference is None


def test_predict_without_a_checkpoint_uses_the_reference_weights_on_any_folder(root, weights, tmp_path):
    level = tmp_path / "level"
    write_dataset_split(level, "evaluation", _scenes(np.random.default_rng(9), "x", [ANN_ARBOR] * 3))
    predicted = predict_checkpoint("cnn", None, data_dir=level, split="evaluation", preset="tiny")
    assert predicted.prediction.submission.metadata["reference_weights"] == "cnn-tiny.pt"
    assert predicted.prediction.submission.n > 0


def test_a_folder_without_a_train_split_is_predicted_with_the_reference_weights(root, weights, tmp_path):
    level = tmp_path / "level"
    write_dataset_split(level, "evaluation", _scenes(np.random.default_rng(9), "x", [ANN_ARBOR] * 3))
    result = run_baseline("cnn", "tiny", data_dir=level, out=tmp_path / "l.npz", runs_dir=tmp_path / "runs")
    assert result.dev is None and result.eval is not None and result.trained.reference is not None
    assert load_submission(tmp_path / "l.npz").n == result.eval.submission.n
    with pytest.raises(BenchmarkError, match="has no train split to train cnn on, and the shipped reference weights "
                                             "are of another config or seed"):
        run_baseline("cnn", "tiny", data_dir=level, seed=3, runs_dir=tmp_path / "runs")
    assert run_baseline("constant_velocity", data_dir=level).eval is not None  # needs no weights


def test_without_reference_weights_the_errors_say_what_to_give(root, tmp_path, monkeypatch):
    monkeypatch.setattr(reference_weights, "WEIGHTS_DIR", tmp_path / "none")
    level = tmp_path / "level"
    write_dataset_split(level, "evaluation", _scenes(np.random.default_rng(9), "x", [ANN_ARBOR] * 3))
    with pytest.raises(BenchmarkError, match="no reference weights of this preset are shipped.*bench predict cnn "
                                             "--checkpoint RUN_DIR"):
        run_baseline("cnn", "tiny", data_dir=level)
    with pytest.raises(BenchmarkError, match="no reference weights of its preset 'tiny' are shipped: give --checkpoint"):
        predict_checkpoint("cnn", None, data_dir=level, split="evaluation", preset="tiny")


def test_a_damaged_weights_file_is_named(tmp_path):
    (tmp_path / "cnn-tiny.pt").write_bytes(b"not a torch file")
    with pytest.raises(BenchmarkError, match="cnn-tiny.pt: not readable as reference weights"):
        read_reference("cnn", "tiny", tmp_path)


def test_bench_run_baseline_says_it_used_the_reference_weights(root, weights, tmp_path):
    from benchmark.cli import _register_commands, app

    _register_commands()
    args = ["run-baseline", "cnn", "--preset", "tiny", "--data", str(root), "--out", str(tmp_path / "c.npz"),
            "--runs-dir", str(tmp_path / "runs")]
    used = CliRunner().invoke(app, args, env={"COLUMNS": "200"})
    assert used.exit_code == 0, used.output
    assert "reference weights" in used.output and "--retrain to train again" in used.output
    retrained = CliRunner().invoke(app, [*args, "--retrain"], env={"COLUMNS": "200"})
    assert retrained.exit_code == 0, retrained.output
    assert "trained into" in retrained.output


def test_the_shipping_script_writes_only_from_a_finished_run(root, tmp_path):
    script = load_script("ship_reference_weights")
    with pytest.raises(BenchmarkError, match="no finished run of cnn tiny seed 0"):
        script.ship("cnn", tmp_path / "runs", tmp_path / "w", data_dir=root, preset="tiny")
    assert not (tmp_path / "runs").exists() and not (tmp_path / "w").exists()  # nothing trained, nothing written
    trained = train_baseline("cnn", "tiny", data_dir=root, runs_dir=tmp_path / "runs", reference=False)
    written = script.ship("cnn", tmp_path / "runs", tmp_path / "w", data_dir=root, preset="tiny")
    found = read_reference("cnn", "tiny", tmp_path / "w")
    assert written == found.path and found.best_epochs == trained.best_epochs and len(found.members) == 2
