"""Each cell of the leaderboard tables: a column's value and 95% interval, read from an entry's evaluation.

The evaluation computed them all (:func:`benchmark.evaluate.evaluate` with the leaderboard's scoring
config, :meth:`~benchmark.leaderboard.LeaderboardConfig.scoring_config`, which asks for every interval
the columns show); nothing is scored here. A column the evaluation has no value for, or one undefined
on the subset, is NaN.
"""

from __future__ import annotations

import math

from benchmark import metrics
from benchmark.leaderboard.columns import COLUMNS, Column, Estimate
from benchmark.results import SubsetResult


def estimate(value: float | None, interval: metrics.Interval | None) -> Estimate:
    """An estimate from a value and its interval (None: NaN ends); undefined where the value is."""
    if value is None or not math.isfinite(value):
        return Estimate.undefined()
    if interval is None:
        return Estimate(float(value), math.nan, math.nan)
    return Estimate(float(value), float(interval.low), float(interval.high))


def cell(subset: SubsetResult, column: Column) -> Estimate:
    """The value of ``column`` on one evaluated subset, with its 95% scene-bootstrap interval."""
    if column.subset_only not in (None, subset.name):
        return Estimate.undefined()
    if column.statistic == "ood_roc_auc":
        return estimate(subset.ood_roc_auc, subset.ood_roc_auc_ci95)
    if column.statistic == "value":  # a subset figure (an extension): no interval
        figure = subset.set_metrics.get(column.metric)
        return estimate(None if figure is None else figure.value, None)
    summary = subset.metrics.get(column.metric)
    if summary is None:
        return Estimate.undefined()
    if column.statistic == "mean":
        return estimate(summary.mean, summary.ci95)
    if column.statistic == "r_auc":
        return estimate(summary.r_auc, summary.r_auc_ci95)
    return estimate(summary.f_auc, summary.f_auc_ci95)


def subset_cells(subset: SubsetResult, columns: tuple[Column, ...] = COLUMNS) -> dict[str, Estimate]:
    """Column key -> cell, for every column of ``columns`` on one evaluated subset."""
    return {c.key: cell(subset, c) for c in columns}
