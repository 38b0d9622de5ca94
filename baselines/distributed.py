"""Where a training process stands in a torchrun job, and its share of every epoch.

Under ``torchrun`` the process group comes from torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK,
MASTER_ADDR, MASTER_PORT): NCCL on CUDA, gloo on CPU; without it a process runs alone as rank 0 of 1.
Each of W ranks takes a contiguous slice of every global batch of the epoch's seeded order
(:class:`RankSampler`), so the W ranks' step j together covers the requests of a single process's step j.
"""

from __future__ import annotations

import datetime
import os
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import Sampler

from benchmark.data.torch_dataset import request_order
from benchmark.errors import BenchmarkError


class DistributedContext(NamedTuple):
    """This process's place in the job: rank, world size and the device it runs on."""

    rank: int
    world_size: int
    device: torch.device


# how long a collective waits for the slowest rank; rank 0 scores the whole dev split between two
# barriers (at `large` size, 0.33 M requests, tens of minutes on a GPU's loader cores), far longer than
# NCCL's default of 10 minutes
DEFAULT_TIMEOUT_MINUTES = 120.0


def check_device(device: str) -> None:
    """Refuse a device this machine does not have, before any data is opened.

    Raises:
        BenchmarkError: not ``cpu`` or ``cuda``, or ``cuda`` where torch sees no CUDA device (with why).
    """
    if device not in ("cpu", "cuda"):
        raise BenchmarkError(f"--device must be cpu or cuda; got {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        build = "this torch is a CPU-only build" if torch.version.cuda is None else \
            f"this torch is built for CUDA {torch.version.cuda}, but no GPU or driver is visible"
        raise BenchmarkError(f"--device cuda was asked for, but torch sees no CUDA device ({build}); "
                             "use --device cpu")


def init_distributed(device: str = "cpu", timeout_minutes: float | None = None) -> DistributedContext:
    """Join the process group torchrun described in the environment, or run alone when it did not.

    Args:
        device: ``"cpu"`` (gloo) or ``"cuda"`` (NCCL, one GPU per local rank).
        timeout_minutes: how long a collective waits for the other ranks (default
            :data:`DEFAULT_TIMEOUT_MINUTES`, or ``SHIFTS_BENCH_DIST_TIMEOUT_MINUTES`` from the environment).
    """
    check_device(device)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world == 1 and not dist.is_initialized():
        return DistributedContext(0, 1, torch.device(device))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if device == "cuda":
        torch.cuda.set_device(local_rank)
    if not dist.is_initialized():
        minutes = timeout_minutes or float(os.environ.get("SHIFTS_BENCH_DIST_TIMEOUT_MINUTES", DEFAULT_TIMEOUT_MINUTES))
        dist.init_process_group("nccl" if device == "cuda" else "gloo", timeout=datetime.timedelta(minutes=minutes))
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
    """This rank's share of an epoch: a contiguous slice of every global batch.

    With W ranks and a global batch of B (``b = B / W`` per rank), rank r takes
    ``order[j B + r b : j B + (r + 1) b]`` for every whole global batch j, so step j of the W ranks
    together covers ``order[j B : (j + 1) B]``, exactly the requests of step j of a single process, and
    each rank's slice keeps the scene grouping of the order (a loader worker converts each scene once).
    Without ``global_batch`` a rank takes every W-th request instead.
    """

    def __init__(self, dataset: Any, seed: int, rank: int = 0, world_size: int = 1, grouped: bool = True,
                 global_batch: int | None = None) -> None:
        if global_batch is not None and global_batch % world_size:
            raise BenchmarkError(f"global batch {global_batch} does not split over {world_size} ranks")
        self.dataset, self.seed, self.rank, self.world_size, self.grouped = dataset, seed, rank, world_size, grouped
        self.global_batch = global_batch
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Use the order of ``epoch``."""
        self.epoch = epoch

    def __iter__(self):
        order = epoch_order(self.dataset, self.seed * 1_000_003 + self.epoch, self.grouped)
        if self.global_batch is None:
            usable = len(order) - len(order) % self.world_size
            return iter(order[self.rank : usable : self.world_size].tolist())
        b = self.global_batch // self.world_size
        batches = order[: len(order) // self.global_batch * self.global_batch].reshape(-1, self.global_batch)
        return iter(batches[:, self.rank * b : (self.rank + 1) * b].reshape(-1).tolist())

    def __len__(self) -> int:
        if self.global_batch is None:
            return len(self.dataset) // self.world_size
        return len(self.dataset) // self.global_batch * (self.global_batch // self.world_size)


def mean_over_ranks(values: torch.Tensor) -> None:
    """Average ``values`` over the ranks in place; it must be on the rank's device (NCCL takes no CPU tensor)."""
    dist.all_reduce(values)
    values /= dist.get_world_size()


def broadcast_from_rank0(value: int, ctx: DistributedContext) -> int:
    """Rank 0's ``value`` on every rank, sent as a tensor on ``ctx.device`` (NCCL takes no CPU tensor)."""
    carrier = torch.tensor([value], dtype=torch.int64, device=ctx.device)
    dist.broadcast(carrier, src=0)
    return int(carrier.item())


def default_loader_workers() -> int:
    """Loader workers per GPU when none are asked for: the cores this process may use, shared by the GPUs
    of this machine (torchrun's local world), one left for the training process itself."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    local = int(os.environ.get("LOCAL_WORLD_SIZE", "1"))
    return max(1, cores // max(1, local) - 1)


def fast_cuda() -> None:
    """TF32 matrix products and convolutions, cuDNN autotuning: the CUDA settings the paper presets train under."""
    torch.backends.cuda.matmul.allow_tf32 = True
    torch.backends.cudnn.allow_tf32 = True
    torch.backends.cudnn.benchmark = True


def context(device: str | torch.device) -> DistributedContext:
    """This process's place in the process group already joined (rank 0 of 1 without one), on ``device``."""
    device = torch.device(device)
    if dist.is_available() and dist.is_initialized():
        return DistributedContext(dist.get_rank(), dist.get_world_size(), device)
    return DistributedContext(0, 1, device)
