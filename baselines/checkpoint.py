"""Training checkpoints: what they hold, writing them atomically, reading them back, resuming.

A checkpoint is a dict of tensors and plain Python (loadable with ``weights_only=True``): the model's
weights, the optimiser's state and kind, step and epoch, the torch RNG state, the epoch history, the
best epoch so far, and the run's identity (model config, training config, seed, run description with
the baseline config and data fingerprint) plus provenance (package version, git commit).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import torch
from torch import nn

from benchmark.errors import BenchmarkError
from benchmark.io import atomic_path
from benchmark.provenance import provenance

log = logging.getLogger(__name__)

CHECKPOINT_FORMAT = "shifts-bench-checkpoint/1"
IDENTITY_KEYS = ("model_config", "train_config", "seed", "run")  # a resumed run must match all of them


def make_checkpoint(model: nn.Module, optimizer: torch.optim.Optimizer | None, optimizer_kind: str | None,
                    identity: dict[str, Any], progress: dict[str, Any]) -> dict[str, Any]:
    """The checkpoint dict.

    Args:
        model: the (unwrapped) model.
        optimizer: its optimiser, or None for a weights-only checkpoint (``best.pt``).
        optimizer_kind: ``"adamw"`` or ``"sgd"``.
        identity: :data:`IDENTITY_KEYS` of the run.
        progress: ``step``, ``epoch``, ``completed``, ``history``, ``best_epoch``, ``best_score``.
    """
    return {
        "format": CHECKPOINT_FORMAT,
        **identity,
        **progress,
        "provenance": provenance(),
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "optimizer_kind": optimizer_kind,
        "rng": {"torch": torch.get_rng_state(),
                "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []},
    }


def save_checkpoint(path: str | os.PathLike[str], checkpoint: dict[str, Any]) -> None:
    """Write atomically: a reader sees the previous checkpoint or the complete new one."""
    with atomic_path(path) as tmp:
        torch.save(checkpoint, tmp)


def load_checkpoint(path: str | os.PathLike[str], map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Raises:
        BenchmarkError: a missing file or one that is not a checkpoint of this package.
    """
    path = Path(path)
    if not path.is_file():
        raise BenchmarkError(f"no checkpoint at {path}")
    try:
        checkpoint = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:  # torch raises several unrelated types for a bad file
        raise BenchmarkError(f"{path} is not a readable checkpoint: {error}") from error
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != CHECKPOINT_FORMAT:
        raise BenchmarkError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint")
    return checkpoint


def restore_cuda_rng(states: list[torch.Tensor], path: Path) -> int:
    """Restore the saved per-GPU RNG states for the GPUs present (the first ``min(saved, present)``).

    A run resumed on another number of GPUs (or on none) restores what it can and logs what it could
    not; the training's own draws are keyed by seed, epoch and request and do not depend on these states.

    Returns:
        How many device states were restored.
    """
    present = torch.cuda.device_count() if torch.cuda.is_available() else 0
    restored = min(len(states), present)
    for device in range(restored):
        torch.cuda.set_rng_state(states[device], device)
    if len(states) != present and (states or present):
        log.info("%s: RNG states of %d GPU(s) saved, %d present; restored %d", path, len(states), present, restored)
    return restored


def resume_state(path: Path, identity: dict[str, Any], model: nn.Module) -> dict[str, Any]:
    """Load weights and RNG state from the checkpoint at ``path`` into ``model`` and this process.

    Returns:
        ``epoch``, ``step``, ``history``, ``best_epoch``, ``best_score``, ``optimizer_kind``, ``optimizer``.

    Raises:
        BenchmarkError: the checkpoint belongs to another run (naming the field that differs).
    """
    checkpoint = load_checkpoint(path)
    for key in IDENTITY_KEYS:
        if checkpoint[key] != identity[key]:
            raise BenchmarkError(f"{path} belongs to another run ({key} differs: {checkpoint[key]!r} there, "
                                 f"{identity[key]!r} here); remove it or pick another output folder")
    model.load_state_dict(checkpoint["model"])
    torch.set_rng_state(checkpoint["rng"]["torch"])
    restore_cuda_rng(checkpoint["rng"]["cuda"], path)
    return {key: checkpoint[key] for key in ("epoch", "step", "history", "best_epoch", "best_score",
                                            "optimizer_kind", "optimizer")}
