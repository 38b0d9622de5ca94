"""The columns of the leaderboard tables and how each cell and its 95% interval is obtained.

Every cell is computed from an entry's per-request table on one subset with the functions of
:mod:`benchmark.metrics`; every interval is a scene bootstrap (requests of one scene resampled
together) with the leaderboard's ``n_resamples`` and ``seed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from benchmark import metrics

if TYPE_CHECKING:
    from benchmark.leaderboard import LeaderboardConfig, ScoredEntry


@dataclass(frozen=True)
class Column:
    """One column of the ranked tables.

    Attributes:
        key: identifier used in CSV/JSON headers and data attributes.
        label: human-readable header.
        metric: the per-request column it is computed from (``uncertainty`` for OOD ROC-AUC).
        statistic: ``"mean"``, ``"r_auc"`` (area under the retention curve), ``"f_auc"`` (area under the
            F1 retention curve) or ``"ood_roc_auc"`` (ROC-AUC of uncertainty for is_ood).
        lower_is_better: the direction in which the column is better.
        subset_only: the only subset on which the column is defined, None for all subsets
            (OOD ROC-AUC needs both in-distribution and shifted requests).
    """

    key: str
    label: str
    metric: str
    statistic: str
    lower_is_better: bool
    subset_only: str | None = None

    @property
    def direction(self) -> str:
        """"lower" or "higher" (is better)."""
        return "lower" if self.lower_is_better else "higher"


COLUMNS: tuple[Column, ...] = (
    Column("r_auc_cnll", "R-AUC cNLL", "cnll", "r_auc", True),
    Column("cnll", "cNLL", "cnll", "mean", True),
    Column("min_ade", "minADE (m)", "min_ade", "mean", True),
    Column("min_fde", "minFDE (m)", "min_fde", "mean", True),
    Column("weighted_ade", "weightedADE (m)", "weighted_ade", "mean", True),
    Column("r_auc_weighted_ade", "R-AUC weightedADE", "weighted_ade", "r_auc", True),
    Column("f1_auc_weighted_ade", "F1-AUC weightedADE", "weighted_ade", "f_auc", False),
    Column("ood_roc_auc", "OOD ROC-AUC", "uncertainty", "ood_roc_auc", False, subset_only="full"),
    Column("miss_rate_2m", "miss rate 2 m", "miss_rate_2m", "mean", True),
)
COLUMNS_BY_KEY = {c.key: c for c in COLUMNS}
RANK_COLUMN = "r_auc_cnll"  # the Shifts challenge's headline metric


@dataclass(frozen=True)
class Estimate:
    """A value with its 95% scene-bootstrap interval; NaN where undefined on the subset."""

    value: float
    low: float
    high: float

    @classmethod
    def undefined(cls) -> Estimate:
        """The estimate of a column not defined on a subset."""
        return cls(math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class PairedTest:
    """Difference ``b - a`` of a statistic on the same requests, with interval and p-value."""

    difference: float
    low: float
    high: float
    p_value: float


def _arrays(entry: ScoredEntry, mask: np.ndarray, metric: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    table = entry.per_request
    values = table[metric].to_numpy(np.float64)[mask]
    return values, table["uncertainty"].to_numpy(np.float64)[mask], table["scene_id"].to_numpy()[mask]


def _estimate(entry: ScoredEntry, column: Column, mask: np.ndarray, config: LeaderboardConfig) -> Estimate:
    if column.subset_only is not None and not mask.all():
        return Estimate.undefined()
    if column.metric not in entry.per_request.columns:
        return Estimate.undefined()
    values, uncertainty, scenes = _arrays(entry, mask, column.metric)
    if values.size == 0:
        return Estimate.undefined()
    is_ood = entry.per_request["is_ood"].to_numpy(bool)[mask]
    if column.statistic == "mean":
        value = float(values.mean())
    elif column.statistic == "r_auc":
        value = float(metrics.r_auc(values, uncertainty))
    elif column.statistic == "f_auc":
        value = float(metrics.f_beta_retention(values, uncertainty).f_auc)
    else:
        value = float(metrics.ood_roc_auc(uncertainty, is_ood))
    if not math.isfinite(value):
        return Estimate.undefined()
    interval = metrics.scene_bootstrap(
        values, scenes, statistic=column.statistic, uncertainty=uncertainty, is_ood=is_ood,
        n_resamples=config.n_resamples, seed=config.seed,
    )
    return Estimate(value, float(interval.low), float(interval.high))


def estimate_cells(entry: ScoredEntry, subset: str, mask: np.ndarray,
                   config: LeaderboardConfig) -> dict[str, Estimate]:
    """Every column's estimate for ``entry`` on the requests selected by ``mask``.

    Args:
        entry: a scored entry.
        subset: the subset name ``mask`` selects (columns restricted to another subset are undefined).
        mask: (N,) bool over the entry's per-request rows.
        config: resamples and seed of the intervals.
    """
    del subset  # the mask decides; kept in the signature so that callers name what they ask for
    return {c.key: _estimate(entry, c, mask, config) for c in COLUMNS}


def paired_rank_test(leader: ScoredEntry, entry: ScoredEntry, mask: np.ndarray,
                     config: LeaderboardConfig) -> PairedTest:
    """Paired scene bootstrap of R-AUC cNLL: ``entry`` minus ``leader`` on the same resampled scenes."""
    values_a, uncertainty_a, scenes = _arrays(leader, mask, "cnll")
    values_b, uncertainty_b, _ = _arrays(entry, mask, "cnll")
    result = metrics.paired_bootstrap(
        values_a, values_b, scenes, n_resamples=config.n_resamples, seed=config.seed,
        statistic="r_auc", uncertainty_a=uncertainty_a, uncertainty_b=uncertainty_b,
    )
    return PairedTest(float(result.difference), float(result.interval.low), float(result.interval.high),
                      float(result.p_value))
