import dataclasses

import numpy as np
import pytest
import torch

from baselines.batch import model_inputs
from baselines.checkpoint import load_checkpoint
from baselines.losses import motion_loss
from baselines.registry import config_from_dict, get_baseline
from baselines.augment import AugmentConfig
from baselines.train import TrainConfig, dev_subset, selection_score, train
from benchmark.data.torch_dataset import collate
from benchmark.errors import BenchmarkError
from benchmark.provenance import package_version

from baseline_helpers import small, split

LEARNED = ["cnn", "vit_transformer"]


def _setup(name, **train_changes):
    spec = get_baseline(name)
    config = small(spec.config("tiny"))
    config = dataclasses.replace(config, train=dataclasses.replace(config.train, **train_changes))
    return spec, config


def _loss(model, batch):
    model.eval()
    with torch.no_grad():
        out = model(*model_inputs(batch, "cpu", model.noise_shape, (0, 99)))
        return motion_loss(out.trajectories, out.logits, out.uncertainty, batch["ground_truth"],
                           batch["has_ground_truth"]).total.item()


@pytest.mark.parametrize("name", LEARNED)
def test_a_few_epochs_reduce_the_loss(name, tmp_path):
    spec, config = _setup(name, adamw_epochs=5, sgd_epochs=0)
    data = split(64, "train", ood_fraction=0.0)
    batch = collate([data[i] for i in range(32)])
    model = spec.factory(config, 0)
    before = _loss(model, batch)
    train(model, config.train, data, out_dir=tmp_path, seed=0)
    after = _loss(model, batch)
    assert after < 0.6 * before, (before, after)


def test_checkpoint_carries_config_seed_version_and_state(tmp_path):
    spec, config = _setup("cnn", adamw_epochs=1)
    model = spec.factory(config, 7)
    result = train(model, config.train, split(32, "train"), split(8, "dev"), out_dir=tmp_path, seed=7,
                   run_info={"baseline": "cnn", "config": dataclasses.asdict(config)})
    last = load_checkpoint(result.last_path)
    assert last["seed"] == 7 and last["completed"] and last["epoch"] == 1
    assert last["provenance"]["package_version"] == package_version()
    assert config_from_dict(spec.config_cls, last["run"]["config"]) == config
    assert last["train_config"]["global_batch_size"] == config.train.global_batch_size
    assert last["optimizer_kind"] == "adamw" and last["optimizer"]["state"]
    assert last["step"] == 2 and isinstance(last["rng"]["torch"], torch.Tensor)
    # the weights load into a fresh model and predict exactly as the trained one
    fresh = spec.factory(config, 0)
    fresh.load_state_dict(load_checkpoint(result.best_path)["model"])
    batch = collate([split(4, "x")[i] for i in range(4)])
    a = model.eval()(*model_inputs(batch, "cpu", None, (0,)))
    b = fresh.eval()(*model_inputs(batch, "cpu", None, (0,)))
    torch.testing.assert_close(a.trajectories, b.trajectories, rtol=0, atol=0)


class Interrupted(Exception):
    pass


@pytest.mark.parametrize("name", LEARNED)
def test_resume_continues_exactly_as_an_uninterrupted_run(name, tmp_path):
    # vit tiny: 1 AdamW epoch then 1 SGD epoch, so the resume also crosses the optimiser switch
    phases = {"adamw_epochs": 1, "sgd_epochs": 1} if name == "vit_transformer" else {"adamw_epochs": 2}
    spec, config = _setup(name, **phases)
    data, dev = split(48, "train"), split(8, "dev")
    straight = spec.factory(config, 0)
    train(straight, config.train, data, dev, out_dir=tmp_path / "straight", seed=0)

    def stop(record):
        if record.epoch == 1:
            raise Interrupted

    first = spec.factory(config, 0)
    with pytest.raises(Interrupted):
        train(first, config.train, data, dev, out_dir=tmp_path / "resumed", seed=0, on_epoch_end=stop)
    torch.manual_seed(12345)  # a different global RNG state must not matter: the checkpoint restores it
    resumed = spec.factory(config, 0)
    result = train(resumed, config.train, data, dev, out_dir=tmp_path / "resumed", seed=0)
    assert result.resumed_epochs == 1 and [r.epoch for r in result.history] == [1, 2]
    for (key, a), b in zip(straight.state_dict().items(), resumed.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=key)


def test_resume_refuses_a_checkpoint_of_another_run(tmp_path):
    spec, config = _setup("cnn", adamw_epochs=1)
    data = split(32, "train")
    train(spec.factory(config, 0), config.train, data, out_dir=tmp_path, seed=0)
    with pytest.raises(BenchmarkError, match="belongs to another run \\(seed differs"):
        train(spec.factory(config, 1), config.train, data, out_dir=tmp_path, seed=1)


def test_finished_run_is_returned_without_training(tmp_path):
    spec, config = _setup("cnn", adamw_epochs=1)
    data = split(32, "train")
    model = spec.factory(config, 0)
    train(model, config.train, data, out_dir=tmp_path, seed=0)
    again = spec.factory(config, 0)
    result = train(again, config.train, data, out_dir=tmp_path, seed=0)
    assert result.resumed_epochs == 1
    torch.testing.assert_close(model.state_dict(), again.state_dict(), rtol=0, atol=0)


@pytest.mark.parametrize("select_by", ["r_auc_cnll_all", "cnll_in"])
def test_best_checkpoint_is_the_epoch_of_the_best_dev_figure(tmp_path, select_by):
    # a large lr makes epochs worse and better
    spec, config = _setup("cnn", adamw_epochs=4, adamw_lr=3e-2, select_by=select_by)
    result = train(spec.factory(config, 0), config.train, split(32, "train"), split(16, "dev"), out_dir=tmp_path,
                   seed=0)
    scores = [r.dev[select_by] for r in result.history]
    assert result.best_epoch == 1 + int(np.argmin(scores))
    assert load_checkpoint(result.best_path)["epoch"] == result.best_epoch
    assert set(result.history[0].dev) >= {"cnll_in", "cnll_shifted", "min_ade_in", "min_fde_shifted", "r_auc_cnll_all"}


def test_selection_falls_back_when_the_figure_is_missing_and_refuses_unknown_names():
    assert selection_score({"r_auc_cnll_all": 3.0, "cnll_in": 1.0}, "r_auc_cnll_all", 9.0) == 3.0
    assert selection_score({"cnll_in": 1.0, "cnll_all": 2.0}, "r_auc_cnll_all", 9.0) == 1.0
    assert selection_score({"r_auc_cnll_all": float("nan"), "cnll_all": 2.0}, "r_auc_cnll_all", 9.0) == 2.0
    assert selection_score({}, "r_auc_cnll_all", 9.0) == 9.0
    with pytest.raises(BenchmarkError, match="select_by must be one of"):
        TrainConfig(select_by="accuracy")


def test_augmentation_changes_what_training_sees(tmp_path):
    spec, config = _setup("vit_transformer", adamw_epochs=1, sgd_epochs=0)
    assert config.train.augment.enabled  # the tiny presets train with it
    data = split(32, "train")
    weights = {}
    for on in (True, False):
        model = spec.factory(config, 0)
        changes = {} if on else {"augment": AugmentConfig()}
        train(model, dataclasses.replace(config.train, **changes), data, out_dir=tmp_path / str(on), seed=0)
        weights[on] = torch.cat([p.detach().flatten() for p in model.parameters()])
    assert not torch.allclose(weights[True], weights[False])


def test_training_split_smaller_than_a_batch_is_an_error(tmp_path):
    spec, config = _setup("cnn", global_batch_size=64)
    with pytest.raises(BenchmarkError, match="the training split has 10 requests, fewer than one global batch of 64"):
        train(spec.factory(config, 0), config.train, split(10, "train"), out_dir=tmp_path)


def test_schedule_warms_up_decays_and_restarts():
    config = TrainConfig(adamw_epochs=4, sgd_epochs=4, adamw_lr=1e-3, warmup_epochs=1, min_lr_ratio=0.0,
                         sgd_lr=1e-2, restart_epochs=2)
    lrs = [config.learning_rate(step, 10) for step in range(80)]
    assert [k for k, _ in lrs] == ["adamw"] * 40 + ["sgd"] * 40
    adamw = [lr for _, lr in lrs[:40]]
    assert adamw[0] == pytest.approx(1e-4) and adamw[9] == pytest.approx(1e-3)  # linear warm-up over 10 steps
    assert all(a >= b for a, b in zip(adamw[9:], adamw[10:]))  # cosine decay
    sgd = [lr for _, lr in lrs[40:]]
    assert sgd[0] == pytest.approx(1e-2) and sgd[20] == pytest.approx(1e-2)  # a restart every 2 epochs
    assert sgd[19] < 1e-4


def test_with_epochs_keeps_the_phase_proportions():
    config = TrainConfig(adamw_epochs=40, sgd_epochs=40)
    assert (config.with_epochs(10).adamw_epochs, config.with_epochs(10).sgd_epochs) == (5, 5)
    assert (config.with_epochs(1).adamw_epochs, config.with_epochs(1).sgd_epochs) == (1, 0)
    with pytest.raises(BenchmarkError, match="epochs must be >= 1"):
        config.with_epochs(0)


@pytest.mark.parametrize("name", LEARNED)
def test_positions_stay_float32_under_bf16_autocast(name):
    # bf16 has 8 mantissa bits: 0.25 m steps at 50 m; positions must be accumulated in float32
    spec, config = _setup(name)
    model = spec.factory(config, 0)
    batch = collate([split(2, "amp")[i] for i in range(2)])
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = model(*model_inputs(batch, "cpu", model.noise_shape, (0,)))
    assert out.trajectories.dtype == torch.float32


def test_dev_subset_is_evenly_spaced_and_fixed():
    data = split(100, "dev")
    subset = dev_subset(data, 5)
    assert list(subset.indices) == [0, 25, 50, 74, 99] and list(dev_subset(data, 5).indices) == list(subset.indices)
    assert dev_subset(data, None) is data and dev_subset(data, 500) is data
    assert subset[1]["track_id"] == 25


def test_training_scores_only_the_dev_subset(tmp_path, monkeypatch):
    import baselines.train as train_module

    seen = []
    real = train_module.evaluate_dev
    def spy(model, dev, *args):
        seen.append(len(dev))
        return real(model, dev, *args)

    monkeypatch.setattr(train_module, "evaluate_dev", spy)
    spec, config = _setup("cnn", adamw_epochs=1, dev_requests=6)
    train(spec.factory(config, 0), config.train, split(32, "train"), split(20, "dev"), out_dir=tmp_path)
    assert seen == [6]


def test_loader_workers_change_neither_the_weights_nor_the_run(tmp_path):
    spec, config = _setup("cnn", adamw_epochs=1)
    data, dev = split(32, "train"), split(8, "dev")
    alone = spec.factory(config, 0)
    first = train(alone, config.train, data, dev, out_dir=tmp_path / "alone", seed=0)
    workers = spec.factory(config, 0)
    second = train(workers, config.train, data, dev, out_dir=tmp_path / "workers", seed=0, num_workers=2)
    torch.testing.assert_close(alone.state_dict(), workers.state_dict(), rtol=0, atol=0)
    assert first.history[0].dev == second.history[0].dev and first.history[0].dev  # dev scored by workers too
    again = spec.factory(config, 0)  # the finished run is found, not refused as another run's
    assert train(again, config.train, data, dev, out_dir=tmp_path / "alone", seed=0, num_workers=1).resumed_epochs == 1
