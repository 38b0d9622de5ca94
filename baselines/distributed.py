"""Where a training process stands in a torchrun job, and its share of every epoch.

Under ``torchrun`` the process group comes from torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK,
MASTER_ADDR, MASTER_PORT): NCCL on CUDA, gloo on CPU; without it a process runs alone as rank 0 of 1.
Each of W ranks takes every W-th request of the epoch's seeded order (:class:`RankSampler`), so the W
ranks' step j together covers the requests of a single process's step j.
"""

from __future__ import annotations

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


def context(device: str | torch.device) -> DistributedContext:
    """This process's place in the process group already joined (rank 0 of 1 without one), on ``device``."""
    device = torch.device(device)
    if dist.is_available() and dist.is_initialized():
        return DistributedContext(dist.get_rank(), dist.get_world_size(), device)
    return DistributedContext(0, 1, device)
