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
from benchmark.report.intervals import f_auc_interval, ood_roc_auc_interval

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


def _with_interval(value: float, interval: metrics.Interval) -> Estimate:
    if not math.isfinite(value):
        return Estimate.undefined()
    return Estimate(float(value), float(interval.low), float(interval.high))


def estimate_cells(entry: ScoredEntry, subset: str, mask: np.ndarray,
                   config: LeaderboardConfig) -> dict[str, Estimate]:
    """Every column's estimate and 95% scene-bootstrap interval for ``entry`` on the requests of ``mask``.

    Means and R-AUCs share one :func:`benchmark.metrics.scene_bootstrap` call (the same resamples);
    F1-AUC and OOD ROC-AUC use :mod:`benchmark.report.intervals` with the same seed. A column whose
    per-request metric the evaluation did not produce, or that is undefined on the subset (OOD ROC-AUC
    needs both kinds of request), is NaN.

    Args:
        entry: a scored entry.
        subset: the subset ``mask`` selects; columns restricted to another subset are undefined.
        mask: (N,) bool over the entry's per-request rows.
        config: resamples and seed of the intervals.
    """
    table = entry.per_request
    present = [c for c in COLUMNS if c.metric in table.columns]
    cells = {c.key: Estimate.undefined() for c in COLUMNS}
    if not mask.any():
        return cells
    uncertainty = table["uncertainty"].to_numpy(np.float64)[mask]
    scenes = table["scene_id"].to_numpy()[mask]
    column = {c.metric: table[c.metric].to_numpy(np.float64)[mask] for c in present}
    boot = metrics.scene_bootstrap(
        scenes, uncertainty=uncertainty, n_resamples=config.n_resamples, seed=config.seed,
        means={c.metric: column[c.metric] for c in present if c.statistic == "mean"},
        r_auc_errors={c.metric: column[c.metric] for c in present if c.statistic == "r_auc"},
    )
    resampling = {"n_resamples": config.n_resamples, "seed": config.seed}
    for c in present:
        if c.subset_only is not None and c.subset_only != subset:
            continue
        if c.statistic in ("mean", "r_auc"):
            found = (boot.means if c.statistic == "mean" else boot.r_auc)[c.metric]
            cells[c.key] = _with_interval(found.estimate, found.interval)
        elif c.statistic == "f_auc":
            value = metrics.f_beta_retention(column[c.metric], uncertainty).f_auc
            cells[c.key] = _with_interval(value, f_auc_interval(column[c.metric], uncertainty, scenes, **resampling)
                                          if math.isfinite(value) else metrics.Interval(math.nan, math.nan))
        else:
            is_ood = table["is_ood"].to_numpy(bool)[mask]
            value = metrics.ood_roc_auc(uncertainty, is_ood)
            cells[c.key] = _with_interval(value, ood_roc_auc_interval(uncertainty, is_ood, scenes, **resampling)
                                          if math.isfinite(value) else metrics.Interval(math.nan, math.nan))
    return cells


def paired_rank_test(leader: ScoredEntry, entry: ScoredEntry, mask: np.ndarray,
                     config: LeaderboardConfig) -> PairedTest:
    """Paired scene bootstrap of R-AUC cNLL: ``entry`` minus ``leader``, both on the same resampled scenes."""
    values_entry, uncertainty_entry, scenes = _arrays(entry, mask, "cnll")
    values_leader, uncertainty_leader, _ = _arrays(leader, mask, "cnll")
    result = metrics.paired_bootstrap(
        values_entry, values_leader, scenes, statistic="r_auc", uncertainty_a=uncertainty_entry,
        uncertainty_b=uncertainty_leader, n_resamples=config.n_resamples, seed=config.seed,
    )
    return PairedTest(float(result.difference), float(result.interval.low), float(result.interval.high),
                      float(result.p_value))
