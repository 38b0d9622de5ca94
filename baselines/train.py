"""One training loop for the learned baselines: seeded, resumable, one process or DDP under torchrun.

Schedule (the winning Shifts entry's): AdamW with linear warm-up and cosine decay for
``adamw_epochs``, then SGD with momentum and cosine warm restarts for ``sgd_epochs``. The learning rate
is a pure function of the step, so a checkpoint needs only the step to resume it.

Reproducibility: the epoch's order is a permutation seeded by ``(seed, epoch)`` (:class:`RankSampler`),
the decoder noise is keyed by ``(seed, epoch, request)`` (:mod:`baselines.batch`), and a checkpoint
carries weights, optimiser state, step and torch RNG state; an interrupted run resumed from its last
checkpoint continues exactly as if it had not stopped. The global batch is fixed; each of W ranks
takes ``global_batch_size / W`` requests of the same global batch, so a W-rank run follows the
single-process run (up to float summation order) for models without batch statistics.

Under ``torchrun`` the process group comes from torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK,
MASTER_ADDR, MASTER_PORT): NCCL on CUDA, gloo on CPU. See docs/training.md.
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
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Sampler

from baselines.augment import AugmentConfig, augment_batch
from baselines.batch import model_inputs
from baselines.checkpoint import make_checkpoint, resume_state, save_checkpoint
from baselines.losses import motion_loss
from baselines.registry import config_to_dict
from benchmark.data.torch_dataset import collate, request_order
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


class DistributedContext(NamedTuple):
    """This process's place in the job: rank, world size and the device it runs on."""

    rank: int
    world_size: int
    device: torch.device


def init_distributed(device: str = "cpu") -> DistributedContext:
    """Join the process group torchrun described in the environment, or run alone when it did not.

    Args:
        device: ``"cpu"`` (gloo) or ``"cuda"`` (NCCL, one GPU per local rank).
    """
    if device == "cuda" and not torch.cuda.is_available():
        raise BenchmarkError("--device cuda was asked for, but torch sees no CUDA device")
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world == 1 and not dist.is_initialized():
        return DistributedContext(0, 1, torch.device(device))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if device == "cuda":
        torch.cuda.set_device(local_rank)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device == "cuda" else "gloo")
    target = torch.device("cuda", local_rank) if device == "cuda" else torch.device("cpu")
    return DistributedContext(dist.get_rank(), dist.get_world_size(), target)


def shutdown_distributed() -> int:
    """Leave the process group (all ranks together), if one was joined; returns this process's rank.

    The barrier first keeps a rank from tearing down its gloo/NCCL threads while another still talks to it.
    """
    if not (dist.is_available() and dist.is_initialized()):
        return 0
    rank = dist.get_rank()
    dist.barrier()
    dist.destroy_process_group()
    return rank


def epoch_order(dataset: Any, seed: int, grouped: bool = True) -> np.ndarray:
    """(N,) the order of one epoch: the data layer's seeded order for a ``RequestDataset`` (scenes
    shuffled, and requests within them, scenes kept together when ``grouped``), else a seeded permutation."""
    index = getattr(dataset, "index", None)
    if index is not None and hasattr(index, "request_scene"):
        return request_order(index, seed, grouped=grouped)
    return np.random.default_rng(seed).permutation(len(dataset))


class RankSampler(Sampler[int]):
    """This rank's share of an epoch: ``order[rank : N - N % W : W]`` for W ranks.

    With per-rank batches of ``B / W``, step j of the W ranks together covers ``order[j B : (j + 1) B]``,
    exactly the requests of step j of a single process with batch B.
    """

    def __init__(self, dataset: Any, seed: int, rank: int = 0, world_size: int = 1, grouped: bool = True) -> None:
        self.dataset, self.seed, self.rank, self.world_size, self.grouped = dataset, seed, rank, world_size, grouped
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Use the order of ``epoch``."""
        self.epoch = epoch

    def __iter__(self):
        order = epoch_order(self.dataset, self.seed * 1_000_003 + self.epoch, self.grouped)
        usable = len(order) - len(order) % self.world_size
        return iter(order[self.rank : usable : self.world_size].tolist())

    def __len__(self) -> int:
        return len(self.dataset) // self.world_size


def _context(device: str | torch.device) -> DistributedContext:
    device = torch.device(device)
    if dist.is_available() and dist.is_initialized():
        return DistributedContext(dist.get_rank(), dist.get_world_size(), device)
    return DistributedContext(0, 1, device)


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
    ctx = _context(device)
    out_dir = Path(out_dir)
    last_path, best_path = out_dir / "last.pt", out_dir / "best.pt"
    if config.global_batch_size % ctx.world_size:
        raise BenchmarkError(f"global_batch_size {config.global_batch_size} does not split over {ctx.world_size} ranks")
    per_rank = config.global_batch_size // ctx.world_size
    sampler = RankSampler(train_set, seed, ctx.rank, ctx.world_size, config.grouped_shuffle)
    workers = config.num_workers if num_workers is None else num_workers
    loader = DataLoader(train_set, batch_size=per_rank, sampler=sampler, drop_last=True, collate_fn=collate,
                        num_workers=workers, pin_memory=ctx.device.type == "cuda")
    steps_per_epoch = len(loader)
    if steps_per_epoch == 0:
        raise BenchmarkError(f"the training split has {len(train_set)} requests, fewer than one global batch "
                             f"of {config.global_batch_size}")
    identity = {"model_config": config_to_dict(model.config), "train_config": config_to_dict(config), "seed": seed,
                "run": run_info or {}}

    model.to(ctx.device)
    state: dict[str, Any] = {"epoch": 0, "step": 0, "history": [], "best_epoch": 0, "best_score": math.inf,
                             "optimizer_kind": None, "optimizer": None}
    if resume and last_path.exists():
        state = resume_state(last_path, identity, model)
    net: nn.Module = model
    if ctx.world_size > 1:
        if ctx.device.type == "cuda":
            net = nn.SyncBatchNorm.convert_sync_batchnorm(net)
        net = DistributedDataParallel(net, device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None)
    optimizer = None
    if state["optimizer_kind"] is not None and state["epoch"] < config.epochs:
        optimizer = _optimizer(state["optimizer_kind"], net, config)
        optimizer.load_state_dict(state["optimizer"])
    autocast = (torch.autocast("cuda", dtype=torch.bfloat16) if config.bf16 and ctx.device.type == "cuda"
                else contextlib.nullcontext())
    history = [EpochRecord(**record) for record in state["history"]]
    resumed_epochs = state["epoch"]
    step, kind = state["step"], state["optimizer_kind"]
    bars = _progress() if progress and ctx.rank == 0 else None

    with bars or contextlib.nullcontext():
        for epoch in range(state["epoch"], config.epochs):
            sampler.set_epoch(epoch)
            net.train()
            task = bars.add_task(f"epoch {epoch + 1}/{config.epochs}", total=steps_per_epoch, loss=math.nan) \
                if bars else None
            totals = torch.zeros(3, dtype=torch.float64)
            start = time.perf_counter()
            for done_steps, batch in enumerate(loader, start=1):
                kind_now, lr = config.learning_rate(step, steps_per_epoch)
                if kind_now != kind or optimizer is None:
                    kind, optimizer = kind_now, _optimizer(kind_now, net, config)
                for group in optimizer.param_groups:
                    group["lr"] = lr
                if config.augment.enabled:
                    batch = augment_batch(batch, config.augment, (seed, 1 + epoch))
                inputs = model_inputs(batch, ctx.device, model.noise_shape, (seed, 1 + epoch))
                with autocast:
                    out = net(*inputs)
                loss = motion_loss(out.trajectories, out.logits, out.uncertainty,
                                   torch.as_tensor(batch["ground_truth"]).to(ctx.device),
                                   torch.as_tensor(batch["has_ground_truth"]), config.uncertainty_weight)
                optimizer.zero_grad(set_to_none=True)
                loss.total.backward()
                if config.grad_clip_norm is not None:
                    nn.utils.clip_grad_norm_(net.parameters(), config.grad_clip_norm)
                optimizer.step()
                step += 1
                values = torch.tensor([loss.total.item(), loss.nll.item(), loss.uncertainty_rmse.item()],
                                      dtype=torch.float64)
                totals += values
                if bars:
                    total = values[0].item()
                    bars.update(task, advance=1, loss=total)
                    if not bars.console.is_terminal and done_steps % max(1, steps_per_epoch // 10) == 0:
                        # no live bar in a log file: a line every tenth of an epoch instead
                        rate = done_steps * config.global_batch_size / (time.perf_counter() - start)
                        bars.console.print(f"epoch {epoch + 1}/{config.epochs}: {done_steps}/{steps_per_epoch} "
                                           f"steps, loss {total:.3f}, {rate:.0f} samples/s",
                                           markup=False, highlight=False, soft_wrap=True)
            if ctx.world_size > 1:
                dist.all_reduce(totals)
                totals /= ctx.world_size
            seconds = time.perf_counter() - start
            means = (totals / steps_per_epoch).tolist()
            dev = {}
            if dev_set is not None and ctx.rank == 0:
                dev = evaluate_dev(model, dev_subset(dev_set, config.dev_requests), seed, config.eval_batch_size,
                                   ctx.device, workers)
            record = EpochRecord(epoch + 1, means[0], means[1], means[2], lr, seconds,
                                 steps_per_epoch * config.global_batch_size / seconds, dev)
            history.append(record)
            score = selection_score(dev, config.select_by, record.loss)
            if ctx.rank == 0:
                if score < state["best_score"] or state["best_epoch"] == 0:
                    state["best_score"], state["best_epoch"] = score, epoch + 1
                done = {"step": step, "epoch": epoch + 1, "completed": epoch + 1 == config.epochs,
                        "history": [dataclasses.asdict(r) for r in history], "best_epoch": state["best_epoch"],
                        "best_score": state["best_score"]}
                if state["best_epoch"] == epoch + 1:
                    save_checkpoint(best_path, make_checkpoint(model, None, kind, identity, done))
                save_checkpoint(last_path, make_checkpoint(model, optimizer, kind, identity, done))
                log.info("epoch %d/%d loss %.3f nll %.3f dev %s", epoch + 1, config.epochs, record.loss, record.nll,
                         {k: round(v, 3) for k, v in dev.items()})
                if bars:
                    shown = ("cnll_in", "min_ade_in", "cnll_shifted", "min_ade_shifted", "r_auc_cnll_all")
                    figures = ", ".join(f"{k} {dev[k]:.3f}" for k in shown if k in dev)
                    bars.console.print(f"epoch {epoch + 1}/{config.epochs}: loss {record.loss:.3f}, nll {record.nll:.3f}, "
                                       f"{record.samples_per_s:.0f} samples/s" + (f"; dev {figures}" if figures else ""),
                                       markup=False, highlight=False, soft_wrap=True)
            if ctx.world_size > 1:
                dist.barrier()
            if on_epoch_end is not None:
                on_epoch_end(record)
    if ctx.world_size > 1:  # every rank reports the best epoch rank 0 chose
        best = torch.tensor([state["best_epoch"]])
        dist.broadcast(best, src=0)
        state["best_epoch"] = int(best.item())
    return TrainResult(last_path, best_path, state["best_epoch"], history, sum(r.seconds for r in history),
                       resumed_epochs)


def selection_score(dev: dict[str, float], select_by: str, train_loss: float) -> float:
    """The figure best.pt is chosen by: ``dev[select_by]``; without a dev split (or when the figure is
    undefined, e.g. no shifted requests for an R-AUC of them all) the in-distribution cNLL, then the
    full-dev cNLL, then the epoch's training loss."""
    for key in (select_by, "cnll_in", "cnll_all"):
        value = dev.get(key)
        if value is not None and math.isfinite(value):
            return float(value)
    return train_loss


def _progress():
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    TextColumn("loss {task.fields[loss]:.3f}"), console=Console(stderr=True))
