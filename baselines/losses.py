"""Losses shared by the learned baselines.

The trajectory loss is the per-request corrected NLL of ``docs/metrics.md``: the negative log
likelihood of a Gaussian mixture with unit covariance, without its constant,

    cNLL = -log sum_k w_k exp(-1/2 sum_t ||p_kt - g_t||^2),

computed with logsumexp from log-weights so that it stays finite for far-off modes. The uncertainty
head regresses that NLL (detached) with an RMSE loss, as in the winning Shifts entry.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.distributed as dist


def mixture_nll(trajectories: torch.Tensor, log_weights: torch.Tensor, ground_truth: torch.Tensor) -> torch.Tensor:
    """Per-request cNLL of a unit-covariance Gaussian mixture; summed (not averaged) over steps.

    Args:
        trajectories: (B, K, T, 2) predicted modes, metres.
        log_weights: (B, K) log mode weights (e.g. ``log_softmax`` of confidences).
        ground_truth: (B, T, 2) observed future, metres.

    Returns:
        (B,) cNLL >= 0 when the weights sum to 1; computed in float32 or wider.
    """
    dtype = torch.promote_types(trajectories.dtype, torch.float32)  # bf16 under autocast -> float32
    squared = (trajectories.to(dtype) - ground_truth.to(dtype)[:, None]).square().sum(dim=(-2, -1))  # (B, K)
    return -torch.logsumexp(log_weights.to(dtype) - 0.5 * squared, dim=-1)


class MotionLoss(NamedTuple):
    """The training objective and its parts (scalars).

    Attributes:
        total: ``nll + uncertainty_weight * uncertainty_rmse``; the one to backpropagate.
        nll: mean cNLL over the requests with ground truth.
        uncertainty_rmse: RMSE between predicted U and the detached cNLL, over the whole global batch.
    """

    total: torch.Tensor
    nll: torch.Tensor
    uncertainty_rmse: torch.Tensor


def motion_loss(trajectories: torch.Tensor, logits: torch.Tensor, uncertainty: torch.Tensor,
                ground_truth: torch.Tensor, has_ground_truth: torch.Tensor,
                uncertainty_weight: float = 1.0) -> MotionLoss:
    """Mixture NLL plus the RMSE of the uncertainty head against it.

    Under ``torch.distributed`` the RMSE is that of the global batch: every rank's squared errors are
    all-reduced (detached), and the rank's term ``rmse + (mse_rank - mse_rank.detach()) / (2 rmse)``
    has the value of the global RMSE and, once DDP averages gradients, its exact gradient. On one
    process it is the plain RMSE. The mean NLL is per rank, which DDP's gradient average turns into
    the global mean when ranks hold equally many requests with ground truth.

    Args:
        trajectories: (B, K, T, 2) predicted modes.
        logits: (B, K) unnormalised mode confidences.
        uncertainty: (B,) predicted U.
        ground_truth: (B, T, 2).
        has_ground_truth: (B,) bool; requests without ground truth are left out.
        uncertainty_weight: factor of the RMSE term.
    """
    # masked by where() rather than by indexing, which would wait for the device to count the mask
    mask = has_ground_truth.to(trajectories.device, torch.bool, non_blocking=True)
    every = mixture_nll(trajectories, torch.log_softmax(logits.float(), dim=-1), ground_truth)  # (B,)
    nll = torch.where(mask, every, 0.0)
    count = mask.sum().clamp(min=1)
    error = torch.where(mask, uncertainty.float() - every.detach(), 0.0)
    mse = error.square().sum() / count
    global_mse = mse.detach().clone()
    if dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1:
        dist.all_reduce(global_mse)
        global_mse /= dist.get_world_size()
    rmse = global_mse.sqrt().clamp(min=1e-6)
    rmse_term = rmse + (mse - mse.detach()) / (2 * rmse)
    mean_nll = nll.sum() / count
    return MotionLoss(mean_nll + uncertainty_weight * rmse_term, mean_nll.detach(), rmse.detach())
