"""How a leaderboard is scored and compared (:class:`LeaderboardConfig`), and the evaluation that follows from it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from benchmark.leaderboard.columns import COLUMNS, metrics_of
from benchmark.results import EvaluationConfig


@dataclass(frozen=True)
class LeaderboardConfig:
    """How a leaderboard is scored and compared.

    Attributes:
        n_resamples: scene-bootstrap resamples for every interval and every paired test (at least 1).
        seed: seed of all resampling; the same seed gives the same intervals and p-values.
        alpha: significance level of the paired test against the leader (two-sided).
        min_tag_count: per-tag cells with fewer requests than this are hidden (too noisy to read).
        curve_points: points kept from each retention curve for plots and the JSON record.
    """

    n_resamples: int = 1000
    seed: int = 0
    alpha: float = 0.05
    min_tag_count: int = 30
    curve_points: int = 201

    def __post_init__(self) -> None:
        from benchmark.errors import BenchmarkError

        # every cell of a leaderboard has an interval and every entry a paired test: both resample scenes
        if self.n_resamples < 1:
            raise BenchmarkError(f"n_resamples must be at least 1 (every interval and paired test of a leaderboard "
                                 f"resamples scenes); got {self.n_resamples!r}")

    def scoring_config(self) -> dict[str, Any]:
        """The ``evaluate`` options of a leaderboard entry (they are part of its cache key).

        They follow the columns: an R-AUC interval for each R-AUC column, F-beta (and its AUC's interval)
        for each F1-AUC column, the OOD ROC-AUC interval for its column. The intervals are then the
        columns' own (:mod:`benchmark.leaderboard.cells` reads them); the other settings are
        ``evaluate``'s defaults (95% intervals, F1 at 1 m).
        """
        return {"n_resamples": self.n_resamples, "seed": self.seed, "r_auc_intervals": list(metrics_of("r_auc")),
                "f_metrics": list(metrics_of("f_auc")), "f_auc_intervals": list(metrics_of("f_auc")),
                "ood_interval": any(c.statistic == "ood_roc_auc" for c in COLUMNS)}

    def evaluation_config(self) -> EvaluationConfig:
        """The settings of an entry's evaluation (:meth:`scoring_config`), which every cell's interval uses too."""
        options = self.scoring_config()
        return EvaluationConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in options.items()})
