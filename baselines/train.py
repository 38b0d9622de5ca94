"""One training loop for the learned baselines: seeded, resumable, one process or DDP under torchrun.

Schedule (the winning Shifts entry's): AdamW with linear warm-up and cosine decay for
``adamw_epochs``, then SGD with momentum and cosine warm restarts for ``sgd_epochs``. The learning rate
is a pure function of the step, so a checkpoint needs only the step to resume it.

Reproducibility: the epoch's order is a permutation seeded by ``(seed, epoch)``
(:class:`~baselines.distributed.RankSampler`), the decoder noise is keyed by ``(seed, epoch, request)``
(:mod:`baselines.batch`), and a checkpoint carries weights, optimiser state, step and torch RNG state;
an interrupted run resumed from its last checkpoint continues exactly as if it had not stopped. The global batch is fixed; each of W ranks
takes ``global_batch_size / W`` requests of the same global batch, so a W-rank run follows the
single-process run (up to float summation order) for models without batch statistics.

Under ``torchrun`` each process joins the group of :mod:`baselines.distributed` first. See docs/training.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader

from baselines.augment import AugmentConfig, augment_batch
from baselines.batch import model_inputs
from baselines.checkpoint import make_checkpoint, resume_state, save_checkpoint
from baselines.distributed import (
    DistributedContext, RankSampler, broadcast_from_rank0, context, default_loader_workers, fast_cuda, mean_over_ranks,
)
from baselines.losses import motion_loss
from baselines.registry import config_to_dict
from baselines.train_progress import progress_bars, show_step
from benchmark.data.torch_dataset import collate
from benchmark.errors import BenchmarkError

log = logging.getLogger(__name__)

# dev figures best.pt may be chosen by (all lower-is-better); "r_auc_cnll_all" is what the Shifts
# challenge ranked by, on the full development set (in-distribution and shifted together)
SELECTION_METRICS = ("r_auc_cnll_all", "cnll_all", "cnll_in", "min_ade_all")
# the augmentation of the tiny presets, so that every test run exercises it; the reference presets
# (cpu, cpu_small, paper) train without augmentation (docs/training.md)
TEST_AUGMENT = AugmentConfig(max_rotation_deg=10.0, mirror=True)


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation of a learned baseline (AdamW phase, then SGD phase)."""

    adamw_epochs: int = 10
    sgd_epochs: int = 0
    global_batch_size: int = 64  # over all ranks; each rank takes global / world size
    adamw_lr: float = 1e-4
    weight_decay: float = 1e-2  # AdamW, on weights of dim >= 2 only (not biases, norms, positions)
    warmup_epochs: float = 1.0  # linear warm-up at the start of the AdamW phase
    min_lr_ratio: float = 0.01  # the AdamW cosine ends at adamw_lr * min_lr_ratio
    sgd_lr: float = 1e-3
    sgd_momentum: float = 0.9
    restart_epochs: int = 10  # period of the SGD phase's cosine warm restarts
    grad_clip_norm: float | None = 1.0  # metre-scale errors give large first gradients; None disables
    uncertainty_weight: float = 1.0  # factor of the RMSE(U, cNLL) term
    bf16: bool = True  # bf16 autocast, on CUDA only; CPU always runs float32
    num_workers: int = 0  # DataLoader workers per rank; train(num_workers=...) overrides it for one run
    grouped_shuffle: bool = True  # keep a scene's requests together: each scene is read once per epoch
    eval_batch_size: int = 256
    dev_requests: int | None = None  # dev requests scored per epoch (evenly spaced, fixed); None: all of them
    select_by: str = "r_auc_cnll_all"  # the dev figure (lower is better) that picks best.pt; see SELECTION_METRICS
    augment: AugmentConfig = field(default_factory=AugmentConfig)  # training-time raster augmentation

    def __post_init__(self) -> None:
        if self.select_by not in SELECTION_METRICS:
            raise BenchmarkError(f"select_by must be one of {', '.join(SELECTION_METRICS)}; got {self.select_by!r}")

    @property
    def epochs(self) -> int:
        """Total epochs of both phases."""
        return self.adamw_epochs + self.sgd_epochs

    def with_epochs(self, epochs: int) -> TrainConfig:
        """The same schedule over ``epochs`` epochs: both phases scaled, at least one AdamW epoch."""
        if epochs < 1:
            raise BenchmarkError(f"epochs must be >= 1; got {epochs}")
        sgd = round(epochs * self.sgd_epochs / self.epochs) if self.epochs else 0
        sgd = min(sgd, epochs - 1)
        return dataclasses.replace(self, adamw_epochs=epochs - sgd, sgd_epochs=sgd)

    def learning_rate(self, step: int, steps_per_epoch: int) -> tuple[str, float]:
        """``("adamw" | "sgd", lr)`` at optimiser step ``step`` (0-based)."""
        adamw_steps = self.adamw_epochs * steps_per_epoch
        if step < adamw_steps:
            warmup = min(max(1, round(self.warmup_epochs * steps_per_epoch)), adamw_steps)
            if step < warmup:
                return "adamw", self.adamw_lr * (step + 1) / warmup
            progress = (step - warmup) / max(1, adamw_steps - warmup)
            low = self.adamw_lr * self.min_lr_ratio
            return "adamw", low + 0.5 * (self.adamw_lr - low) * (1 + math.cos(math.pi * progress))
        period = max(1, self.restart_epochs * steps_per_epoch)
        return "sgd", 0.5 * self.sgd_lr * (1 + math.cos(math.pi * ((step - adamw_steps) % period) / period))


@dataclass(frozen=True)
class EpochRecord:
    """What one epoch did. ``dev`` holds dev-split means (``cnll_in``, ``cnll_shifted``, ``min_ade_in``, ...)."""

    epoch: int
    loss: float
    nll: float
    uncertainty_rmse: float
    lr: float
    seconds: float
    samples_per_s: float
    dev: dict[str, float] = field(default_factory=dict)
    loader_wait_s: float = 0.0  # of ``seconds``, the time this rank waited for the loader's next batch


@dataclass(frozen=True)
class TrainResult:
    """Where a training run left its checkpoints and how it went.

    Attributes:
        last_path: checkpoint of the last epoch (weights, optimiser, RNG: resumable).
        best_path: weights of the epoch with the best dev figure (``TrainConfig.select_by``; train loss without dev).
        best_epoch: 1-based epoch of ``best_path``.
        history: one record per epoch, resumed epochs included.
        train_seconds: wall time of all epochs, resumed runs included.
        resumed_epochs: epochs that came from an existing checkpoint (all of them: nothing was trained).
    """

    last_path: Path
    best_path: Path
    best_epoch: int
    history: list[EpochRecord]
    train_seconds: float
    resumed_epochs: int = 0


def _optimizer(kind: str, model: nn.Module, config: TrainConfig) -> torch.optim.Optimizer:
    if kind == "sgd":
        return torch.optim.SGD(model.parameters(), lr=config.sgd_lr, momentum=config.sgd_momentum)
    decay = [p for p in model.parameters() if p.dim() >= 2 and p.requires_grad]
    rest = [p for p in model.parameters() if p.dim() < 2 and p.requires_grad]
    return torch.optim.AdamW([{"params": decay, "weight_decay": config.weight_decay},
                              {"params": rest, "weight_decay": 0.0}], lr=config.adamw_lr)


def evaluate_dev(model: nn.Module, dev_set: Any, seed: int, batch_size: int, device: torch.device,
                 num_workers: int = 0) -> dict[str, float]:
    """Dev metrics of one model through the harness scorer: cNLL, its R-AUC, minADE, minFDE per subset
    (see :func:`baselines.predict.summary_metrics`); ``num_workers`` DataLoader workers draw the rasters."""
    from baselines.predict import ModelPredictor, predict_dataset, score_split, summary_metrics

    split = predict_dataset(ModelPredictor([model], seed=seed, device=device), dev_set, batch_size=batch_size,
                            num_workers=num_workers)
    return summary_metrics(score_split(split))


def dev_subset(dev_set: Any, requests: int | None) -> Any:
    """``requests`` evenly spaced requests of ``dev_set`` (the same ones every epoch), or all of it."""
    if requests is None or requests >= len(dev_set):
        return dev_set
    return torch.utils.data.Subset(dev_set, np.linspace(0, len(dev_set) - 1, requests).round().astype(int).tolist())


def train(model: nn.Module, config: TrainConfig, train_set: Any, dev_set: Any | None = None, *,
          out_dir: str | os.PathLike[str], seed: int = 0, run_info: dict[str, Any] | None = None,
          device: str | torch.device = "cpu", resume: bool = True, progress: bool = False,
          on_epoch_end: Callable[[EpochRecord], None] | None = None, num_workers: int | None = None) -> TrainResult:
    """Train ``model`` in place, checkpointing every epoch into ``out_dir``.

    Args:
        model: a fresh member (interface of :mod:`baselines.predict`), on CPU or ``device``.
        config: the optimisation.
        train_set: map-style dataset of the request contract.
        dev_set: the dev split (in-distribution and shifted requests), evaluated every epoch on rank 0.
        out_dir: receives ``last.pt`` (resumable) and ``best.pt`` (weights of the best dev epoch).
        seed: seeds the data order and the noise; recorded in the checkpoints.
        run_info: JSON-able description stored in the checkpoints (baseline name, config, data
            fingerprint); a resumed run must have the same.
        device: this rank's device (``init_distributed().device`` under torchrun).
        resume: continue from ``out_dir/last.pt`` when it exists; a finished run is returned as is.
        progress: show rich progress bars (rank 0 only).
        num_workers: DataLoader workers of this rank (and of rank 0's dev evaluation) instead of
            ``config.num_workers``. Not part of the run's identity: the batches, and so the weights, are
            the same with any number, and a run resumes with another.
        on_epoch_end: called on every rank after each epoch's checkpoint is written.

    Raises:
        BenchmarkError: too few requests for one global batch, a batch that does not split over the
            ranks, or a checkpoint in ``out_dir`` from a different run.
    """
    ctx = context(device)
    out_dir = Path(out_dir)
    paths = (out_dir / "last.pt", out_dir / "best.pt")
    workers = config.num_workers if num_workers is None else num_workers
    if ctx.device.type == "cuda":
        fast_cuda()
        if num_workers is None and config.num_workers == 0:
            workers = default_loader_workers()
    sampler, loader = _loader(train_set, config, ctx, seed, workers)
    identity = {"model_config": config_to_dict(model.config), "train_config": config_to_dict(config), "seed": seed,
                "run": run_info or {}}

    model.to(ctx.device)
    state: dict[str, Any] = {"epoch": 0, "step": 0, "history": [], "best_epoch": 0, "best_score": math.inf,
                             "optimizer_kind": None, "optimizer": None}
    if resume and paths[0].exists():
        state = resume_state(paths[0], identity, model)
    loop = _Loop(model, _parallel(model, ctx), loader, sampler, len(loader), config, ctx, seed, _autocast(config, ctx),
                 state["step"], state["optimizer_kind"])
    if state["optimizer_kind"] is not None and state["epoch"] < config.epochs:
        loop.optimizer = _optimizer(state["optimizer_kind"], loop.net, config)
        loop.optimizer.load_state_dict(state["optimizer"])
    history = [EpochRecord(**record) for record in state["history"]]
    resumed_epochs = state["epoch"]
    if 0 < resumed_epochs < config.epochs and ctx.rank == 0:
        log.warning("resuming %s after epoch %d of %d (its last.pt)", out_dir, resumed_epochs, config.epochs)
    loop.bars = progress_bars() if progress and ctx.rank == 0 else None

    with loop.bars or contextlib.nullcontext():
        for epoch in range(state["epoch"], config.epochs):
            means, lr, seconds, wait = _train_epoch(loop, epoch)
            dev = {}
            if dev_set is not None and ctx.rank == 0:
                dev = evaluate_dev(model, dev_subset(dev_set, config.dev_requests), seed, config.eval_batch_size,
                                   ctx.device, workers)
            record = EpochRecord(epoch + 1, means[0], means[1], means[2], lr, seconds,
                                 loop.steps_per_epoch * config.global_batch_size / seconds, dev, wait)
            history.append(record)
            if ctx.rank == 0:
                _save_epoch(loop, state, history, identity, paths)
            if ctx.world_size > 1:
                dist.barrier()
            if on_epoch_end is not None:
                on_epoch_end(record)
    if ctx.world_size > 1:  # every rank reports the best epoch rank 0 chose
        state["best_epoch"] = broadcast_from_rank0(state["best_epoch"], ctx)
    return TrainResult(paths[0], paths[1], state["best_epoch"], history, sum(r.seconds for r in history),
                       resumed_epochs)


@dataclass
class _Loop:
    """What the steps of :func:`train` share, and the optimisation state that one epoch hands the next."""

    model: nn.Module
    net: nn.Module  # the model, or its DistributedDataParallel wrapper
    loader: DataLoader
    sampler: RankSampler
    steps_per_epoch: int
    config: TrainConfig
    ctx: DistributedContext
    seed: int
    autocast: Any  # bf16 autocast on CUDA, else a null context
    step: int  # optimiser steps taken, over all epochs
    kind: str | None  # "adamw" or "sgd": the optimiser in use; None before the first step
    optimizer: torch.optim.Optimizer | None = None
    bars: Any = None  # rich progress bars, on rank 0 with progress=True


def _loader(train_set: Any, config: TrainConfig, ctx: DistributedContext, seed: int,
            workers: int) -> tuple[RankSampler, DataLoader]:
    """This rank's sampler and loader of ``global_batch_size / W`` requests per step, ``workers`` processes."""
    if config.global_batch_size % ctx.world_size:
        raise BenchmarkError(f"global_batch_size {config.global_batch_size} does not split over {ctx.world_size} ranks")
    per_rank = config.global_batch_size // ctx.world_size
    sampler = RankSampler(train_set, seed, ctx.rank, ctx.world_size, config.grouped_shuffle, config.global_batch_size)
    loader = DataLoader(train_set, batch_size=per_rank, sampler=sampler, drop_last=True, collate_fn=collate,
                        num_workers=workers, pin_memory=ctx.device.type == "cuda", persistent_workers=workers > 0)
    if len(loader) == 0:
        raise BenchmarkError(f"the training split has {len(train_set)} requests, fewer than one global batch "
                             f"of {config.global_batch_size}")
    return sampler, loader


def _parallel(model: nn.Module, ctx: DistributedContext) -> nn.Module:
    """The module the steps run: ``model`` alone, or wrapped for W > 1 ranks (BatchNorm synchronised on CUDA)."""
    if ctx.world_size == 1:
        return model
    net = nn.SyncBatchNorm.convert_sync_batchnorm(model) if ctx.device.type == "cuda" else model
    return DistributedDataParallel(net, device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None)


def _autocast(config: TrainConfig, ctx: DistributedContext) -> Any:
    return (torch.autocast("cuda", dtype=torch.bfloat16) if config.bf16 and ctx.device.type == "cuda"
            else contextlib.nullcontext())


def _train_epoch(loop: _Loop, epoch: int) -> tuple[list[float], float, float, float]:
    """One pass over this rank's share of epoch ``epoch`` (0-based).

    Returns:
        ``(means, lr, seconds, wait)``: the mean loss, NLL and uncertainty RMSE of the epoch's steps
        (averaged over the ranks), the learning rate of its last step, its wall time, and the part of it
        spent waiting for the loader.
    """
    bars = loop.bars
    loop.sampler.set_epoch(epoch)
    loop.net.train()
    task = bars.add_task(f"epoch {epoch + 1}/{loop.config.epochs}", total=loop.steps_per_epoch, loss=math.nan) \
        if bars else None
    totals = torch.zeros(3, dtype=torch.float64, device=loop.ctx.device)  # collectives need ctx.device (NCCL)
    lr = math.nan
    start = time.perf_counter()
    batches, wait = iter(loop.loader), 0.0
    for done_steps in range(1, loop.steps_per_epoch + 1):
        asked = time.perf_counter()
        batch = next(batches)
        wait += time.perf_counter() - asked
        values, lr = _step(loop, batch, epoch)
        totals += values
        if bars:
            show_step(loop, task, epoch, done_steps, values, start)
    if loop.ctx.world_size > 1:
        mean_over_ranks(totals)
    seconds = time.perf_counter() - start
    return (totals / loop.steps_per_epoch).tolist(), lr, seconds, wait


def _step(loop: _Loop, batch: dict[str, Any], epoch: int) -> tuple[torch.Tensor, float]:
    """One optimiser step on ``batch``; returns the (3,) float64 loss, NLL and uncertainty RMSE, and the lr."""
    config, device = loop.config, loop.ctx.device
    kind_now, lr = config.learning_rate(loop.step, loop.steps_per_epoch)
    if kind_now != loop.kind or loop.optimizer is None:
        loop.kind, loop.optimizer = kind_now, _optimizer(kind_now, loop.net, config)
    for group in loop.optimizer.param_groups:
        group["lr"] = lr
    if config.augment.enabled:
        batch = augment_batch(batch, config.augment, (loop.seed, 1 + epoch))
    # every input of the step is sent before the forward pass (non-blocking from pinned memory on CUDA)
    inputs = model_inputs(batch, device, loop.model.noise_shape, (loop.seed, 1 + epoch))
    ground_truth = torch.as_tensor(batch["ground_truth"]).to(device, non_blocking=True)
    has_ground_truth = torch.as_tensor(batch["has_ground_truth"]).to(device, non_blocking=True)
    with loop.autocast:
        out = loop.net(*inputs)
    loss = motion_loss(out.trajectories, out.logits, out.uncertainty, ground_truth, has_ground_truth,
                       config.uncertainty_weight)
    loop.optimizer.zero_grad(set_to_none=True)
    loss.total.backward()
    if config.grad_clip_norm is not None:
        nn.utils.clip_grad_norm_(loop.net.parameters(), config.grad_clip_norm)
    loop.optimizer.step()
    loop.step += 1
    # on the device, no host sync: the epoch's means are read once, at its end
    values = torch.stack([loss.total.detach(), loss.nll, loss.uncertainty_rmse]).to(torch.float64)
    return values, lr


def _save_epoch(loop: _Loop, state: dict[str, Any], history: list[EpochRecord], identity: dict[str, Any],
                paths: tuple[Path, Path]) -> None:
    """Rank 0 after an epoch (the last of ``history``): the best epoch so far, ``best.pt`` when it is this
    one, ``last.pt``, and the epoch's log line."""
    config, record = loop.config, history[-1]
    score = selection_score(record.dev, config.select_by, record.loss)
    if score < state["best_score"] or state["best_epoch"] == 0:
        state["best_score"], state["best_epoch"] = score, record.epoch
    done = {"step": loop.step, "epoch": record.epoch, "completed": record.epoch == config.epochs,
            "history": [dataclasses.asdict(r) for r in history], "best_epoch": state["best_epoch"],
            "best_score": state["best_score"]}
    last_path, best_path = paths
    if state["best_epoch"] == record.epoch:
        save_checkpoint(best_path, make_checkpoint(loop.model, None, loop.kind, identity, done))
    save_checkpoint(last_path, make_checkpoint(loop.model, loop.optimizer, loop.kind, identity, done))
    log.info("epoch %d/%d loss %.3f nll %.3f dev %s", record.epoch, config.epochs, record.loss, record.nll,
             {k: round(v, 3) for k, v in record.dev.items()})
    if loop.bars:
        shown = ("cnll_in", "min_ade_in", "cnll_shifted", "min_ade_shifted", "r_auc_cnll_all")
        figures = ", ".join(f"{k} {record.dev[k]:.3f}" for k in shown if k in record.dev)
        loop.bars.console.print(f"epoch {record.epoch}/{config.epochs}: loss {record.loss:.3f}, nll {record.nll:.3f}, "
                                f"{record.samples_per_s:.0f} samples/s" + (f"; dev {figures}" if figures else ""),
                                markup=False, highlight=False, soft_wrap=True)


def selection_score(dev: dict[str, float], select_by: str, train_loss: float) -> float:
    """The figure best.pt is chosen by: ``dev[select_by]``; without a dev split (or when the figure is
    undefined, e.g. no shifted requests for an R-AUC of them all) the in-distribution cNLL, then the
    full-dev cNLL, then the epoch's training loss."""
    for key in (select_by, "cnll_in", "cnll_all"):
        value = dev.get(key)
        if value is not None and math.isfinite(value):
            return float(value)
    return train_loss
