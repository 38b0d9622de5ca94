"""The columns of the leaderboard tables: the one description the scoring, the cells and the outputs follow.

Each column is a statistic of one per-request metric on a subset: its mean, the R-AUC of its retention
curve, the F1-AUC of its F-beta retention curve, or (for the uncertainty) the OOD ROC-AUC; or a
subset-level extension of the evaluation (``"value"``: Waymo mAP, mode ECE, Spearman, OOD PR-AUC). What an
entry's evaluation computes (:meth:`benchmark.leaderboard.LeaderboardConfig.scoring_config`) is derived
from :data:`COLUMNS`; :data:`HEADLINE_COLUMNS` are the few every short table shows (the compact terminal
tables, ``bench evaluate``'s table, the shift-severity ladder). A new column is one line here: the
evaluation is asked for what it needs, and every output shows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Column:
    """One column of the ranked tables.

    Attributes:
        key: identifier used in CSV/JSON headers and data attributes.
        label: human-readable header.
        metric: the per-request column it is computed from (``uncertainty`` for OOD ROC-AUC).
        statistic: ``"mean"``, ``"r_auc"`` (area under the retention curve), ``"f_auc"`` (area under the
            F1 retention curve), ``"ood_roc_auc"`` (ROC-AUC of uncertainty for is_ood) or ``"value"`` (the
            subset figure ``metric`` of the evaluation's ``set_metrics``; no interval).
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
    # extensions the other motion benchmarks rank by, and the calibration of weights and U
    Column("waymo_miss_rate_5s", "Waymo miss rate 5 s", "waymo_miss_rate_5s", "mean", True),
    Column("waymo_map_5s", "Waymo mAP 5 s", "waymo_map_5s", "value", False),
    Column("waymo_soft_map_5s", "Waymo soft mAP 5 s", "waymo_soft_map_5s", "value", False),
    Column("energy_score", "energy score (m)", "energy_score", "mean", True),
    Column("mode_brier", "mode Brier", "mode_brier", "mean", True),
    Column("mode_ece", "mode ECE", "mode_ece", "value", True),
    Column("spearman_u_cnll", "Spearman U, cNLL", "spearman_u_cnll", "value", False),
    Column("ood_pr_auc", "OOD PR-AUC", "ood_pr_auc", "value", False, subset_only="full"),
)
COLUMNS_BY_KEY = {c.key: c for c in COLUMNS}
RANK_COLUMN = "r_auc_cnll"  # the Shifts challenge's headline metric
RANKED_METRIC = COLUMNS_BY_KEY[RANK_COLUMN].metric  # whose R-AUC is ranked and compared with the leader's
# the ranking: the ranked column, then the columns that break its ties (each lower is better)
RANK_ORDER: tuple[str, ...] = (RANK_COLUMN, "cnll", "min_ade")
# the headline columns: the ranked metric and the three the Shifts paper reports with it
HEADLINE_COLUMNS: tuple[Column, ...] = tuple(COLUMNS_BY_KEY[k] for k in ("r_auc_cnll", "cnll", "min_ade", "min_fde"))


def metrics_of(statistic: str) -> tuple[str, ...]:
    """The metrics of the columns of one statistic, in column order (each once)."""
    return tuple(dict.fromkeys(c.metric for c in COLUMNS if c.statistic == statistic))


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
