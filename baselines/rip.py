"""Robust imitative planning (RIP): aggregating an ensemble of M mixture predictors, as in Shifts.

Every member m predicts K modes p[m, k] with weights w[m, k] and an uncertainty U[m]. RIP pools the
M * K modes as candidate plans and scores plan j under every member by that member's log mixture
density (unit covariance, constant dropped, the negative of the loss of :mod:`baselines.losses`):

    score[m, j] = log sum_k w[m, k] exp(-1/2 sum_t ||plan_jt - p[m, k, t]||^2)

The per-plan aggregation over members (``mean`` = model averaging MA, ``min`` = worst-case model WCM,
``max`` = best-case model BCM, ``mean_plus_std`` = upper quartile UQ, ``mean_minus_std`` = lower LQ)
gives one score per plan; the K best plans are kept and their weights are the softmax of their
aggregated scores. The per-scene U aggregates the members' U heads over members with the same five
rules. Defaults: plans by ``mean`` (MA, the most accurate in the Shifts baselines) and U by
``mean_plus_std``, so that members disagreeing about a scene raise its U, which is what should flag
shifted scenes. With one member the member's own prediction is returned unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from benchmark.errors import BenchmarkError

AGGREGATIONS = ("mean", "min", "max", "mean_plus_std", "mean_minus_std")


@dataclass(frozen=True)
class EnsembleConfig:
    """How many members a learned baseline trains, and how their predictions are combined."""

    size: int = 1  # M members, seeded seed, seed + 1, ...; 1 disables RIP
    plan_aggregation: str = "mean"  # per-plan rule over members (see module docstring)
    uncertainty_aggregation: str = "mean_plus_std"  # per-scene rule over the members' U

    def __post_init__(self) -> None:
        if self.size < 1:
            raise BenchmarkError(f"ensemble size must be >= 1; got {self.size}")
        for name in ("plan_aggregation", "uncertainty_aggregation"):
            if getattr(self, name) not in AGGREGATIONS:
                raise BenchmarkError(f"{name} must be one of {', '.join(AGGREGATIONS)}; got {getattr(self, name)!r}")


def aggregate(values: torch.Tensor, rule: str) -> torch.Tensor:
    """Reduce dim 0 (members) of ``values`` by ``rule``; the std is the population std (M may be 1)."""
    if rule == "mean":
        return values.mean(dim=0)
    if rule == "min":
        return values.min(dim=0).values
    if rule == "max":
        return values.max(dim=0).values
    std = values.std(dim=0, correction=0)
    if rule == "mean_plus_std":
        return values.mean(dim=0) + std
    if rule == "mean_minus_std":
        return values.mean(dim=0) - std
    raise BenchmarkError(f"unknown aggregation {rule!r}; known: {', '.join(AGGREGATIONS)}")


def rip_combine(
    trajectories: torch.Tensor, log_weights: torch.Tensor, uncertainty: torch.Tensor, config: EnsembleConfig,
    num_modes: int | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Combine M members' predictions into one K-mode prediction per request.

    Args:
        trajectories: (M, B, K, T, 2) every member's modes.
        log_weights: (M, B, K) every member's log mode weights.
        uncertainty: (M, B) every member's U.
        config: the aggregation rules.
        num_modes: modes to keep (default K).

    Returns:
        trajectories (B, K', T, 2), weights (B, K') summing to 1, uncertainty (B,).
    """
    m, b, k, t, _ = trajectories.shape
    keep = k if num_modes is None else num_modes
    if m == 1:
        return trajectories[0][:, :keep], log_weights[0][:, :keep].softmax(dim=-1), uncertainty[0]
    plans = trajectories.permute(1, 0, 2, 3, 4).reshape(b, m * k, t, 2)  # (B, J=M*K, T, 2)
    diff = plans[None, :, :, None] - trajectories[:, :, None]  # (M, B, J, K, T, 2)
    squared = diff.square().sum(dim=(-2, -1))  # (M, B, J, K)
    scores = torch.logsumexp(log_weights[:, :, None] - 0.5 * squared, dim=-1)  # (M, B, J)
    plan_scores = aggregate(scores, config.plan_aggregation)  # (B, J)
    best = plan_scores.topk(keep, dim=-1).indices  # (B, K')
    chosen = plans.gather(1, best[..., None, None].expand(b, keep, t, 2))  # (B, K', T, 2)
    weights = plan_scores.gather(1, best).softmax(dim=-1)
    return chosen, weights, aggregate(uncertainty, config.uncertainty_aggregation)
