import numpy as np
import pytest

from baselines import run as run_module
from baselines.run import load_trained, predict_checkpoint, run_baseline, train_baseline
from benchmark.errors import BenchmarkError

from baseline_helpers import small, split


@pytest.fixture
def datasets():
    return {"train": split(48, "train", ood_fraction=0.0), "dev": split(12, "dev"), "eval": split(10, "eval")}


@pytest.fixture
def small_tiny(monkeypatch):
    """Make the learned baselines' tiny presets use the 64-pixel test rasters."""
    from baselines.registry import get_baseline

    for name in ("cnn", "vit_transformer"):
        spec = get_baseline(name)
        monkeypatch.setitem(spec.presets, "tiny", small(spec.presets["tiny"]))


def test_run_trains_then_reuses_the_matching_checkpoints(datasets, tmp_path, small_tiny):
    first = run_baseline("cnn", "tiny", datasets=datasets, runs_dir=tmp_path, seed=2)
    assert not first.trained.reused and first.trained.train_seconds > 0
    assert len(first.trained.members) == 2  # the tiny preset is a two-member RIP ensemble
    files = sorted(p.relative_to(first.trained.run_dir).as_posix() for p in first.trained.run_dir.glob("member-*/*.pt"))
    assert files == ["member-0/best.pt", "member-0/last.pt", "member-1/best.pt", "member-1/last.pt"]
    second = run_baseline("cnn", "tiny", datasets=datasets, runs_dir=tmp_path, seed=2)
    assert second.trained.reused and second.trained.run_dir == first.trained.run_dir
    np.testing.assert_array_equal(first.eval.submission.trajectories, second.eval.submission.trajectories)
    np.testing.assert_array_equal(first.eval.submission.uncertainty, second.eval.submission.uncertainty)
    meta = first.eval.submission.metadata
    assert (meta["method"], meta["preset"], meta["seed"]) == ("cnn", "tiny", 2)
    assert meta["training_seconds"] > 0 and meta["package_version"] and meta["team"] == "shifts-bench"
    assert set(first.eval_metrics) >= {"cnll_in", "cnll_shifted", "cnll_all", "min_ade_in", "min_fde_all"}


def test_other_seed_epochs_or_data_train_a_new_run(datasets, tmp_path, small_tiny):
    base = train_baseline("vit_transformer", "tiny", datasets=datasets, runs_dir=tmp_path)
    seed = train_baseline("vit_transformer", "tiny", datasets=datasets, runs_dir=tmp_path, seed=1)
    epochs = train_baseline("vit_transformer", "tiny", datasets=datasets, runs_dir=tmp_path, epochs=1)
    other_data = {**datasets, "train": split(40, "other")}
    other = train_baseline("vit_transformer", "tiny", datasets=other_data, runs_dir=tmp_path)
    dirs = {base.run_dir, seed.run_dir, epochs.run_dir, other.run_dir}
    assert len(dirs) == 4 and not any(t.reused for t in (seed, epochs, other))
    assert epochs.config.train.epochs == 1


def test_predict_from_the_run_folder_repeats_the_run_predictions(datasets, tmp_path, small_tiny):
    result = run_baseline("cnn", "tiny", datasets=datasets, runs_dir=tmp_path)
    again = predict_checkpoint("cnn", result.trained.run_dir, dataset=datasets["eval"])
    np.testing.assert_array_equal(again.prediction.submission.trajectories, result.eval.submission.trajectories)
    np.testing.assert_array_equal(again.prediction.submission.weights, result.eval.submission.weights)
    assert again.metrics == result.eval_metrics
    member = predict_checkpoint("cnn", result.trained.run_dir / "member-0" / "best.pt", dataset=datasets["eval"])
    assert member.prediction.submission.n == 10


def test_checkpoint_of_another_baseline_is_refused(datasets, tmp_path, small_tiny):
    trained = train_baseline("cnn", "tiny", datasets=datasets, runs_dir=tmp_path)
    with pytest.raises(BenchmarkError, match="is a checkpoint of baseline 'cnn', not 'vit_transformer'"):
        load_trained("vit_transformer", trained.run_dir)


def test_missing_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(BenchmarkError, match="no checkpoint at"):
        load_trained("cnn", tmp_path)


def test_constant_velocity_runs_without_training(datasets, tmp_path):
    result = run_baseline("constant_velocity", datasets=datasets, runs_dir=tmp_path)
    assert result.trained.run_dir is None and not any(tmp_path.iterdir())
    assert result.eval.submission.n == 10 and result.eval.requests_per_s > 0
    with pytest.raises(BenchmarkError, match="does not train; --epochs does not apply"):
        run_baseline("constant_velocity", datasets=datasets, epochs=3)


def test_missing_split_is_named(datasets, tmp_path):
    with pytest.raises(BenchmarkError, match="missing eval"):
        run_baseline("constant_velocity", datasets={k: v for k, v in datasets.items() if k != "eval"})


def test_data_fingerprint_of_a_dataset_without_one_is_an_error():
    with pytest.raises(BenchmarkError, match="cannot tell which data a list holds"):
        run_module.data_fingerprint([1, 2, 3])


def test_default_data_is_the_default_simulated_benchmark(monkeypatch, tmp_path):
    import benchmark.world.generate

    asked = []
    monkeypatch.setattr(benchmark.world.generate, "ensure_benchmark", lambda preset: asked.append(preset) or tmp_path)
    assert run_module.default_data_dir() == tmp_path and asked == ["default"]


def test_constant_velocity_predicts_without_a_checkpoint_and_a_learned_model_asks_for_one(tmp_path, monkeypatch):
    from baselines import reference_weights

    result = predict_checkpoint("constant_velocity", dataset=split(6, "eval"))
    assert result.prediction.submission.n == 6 and "checkpoint" not in result.prediction.submission.metadata
    with pytest.raises(BenchmarkError, match="takes no checkpoint"):
        predict_checkpoint("constant_velocity", tmp_path / "best.pt", dataset=split(6, "eval"))
    monkeypatch.setattr(reference_weights, "WEIGHTS_DIR", tmp_path / "none")  # no weights shipped
    with pytest.raises(BenchmarkError, match="give --checkpoint"):
        predict_checkpoint("cnn", dataset=split(6, "eval"))
