"""The columns of the leaderboard tables and how each cell and its 95% interval is obtained.

Cells come from an entry's evaluation record and per-request table; every interval is a scene
bootstrap (requests of one scene resampled together) with the leaderboard's ``n_resamples`` and
``seed``, so every entry and every statistic of a subset sees the same resamples. Paired comparisons
are those of :func:`benchmark.metrics.paired_bootstrap`, computed from each entry's R-AUC cNLL
replicates (:func:`paired_test`), which :func:`estimate_cells` scores on the same resamples as the
F1-AUC and OOD ROC-AUC intervals.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from benchmark import metrics
from benchmark.report.intervals import f_auc_interval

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
# the columns of the compact terminal table: the ranked metric and the three the Shifts paper reports with it
COMPACT_COLUMNS: tuple[Column, ...] = tuple(COLUMNS_BY_KEY[k] for k in ("r_auc_cnll", "cnll", "min_ade", "min_fde"))
SUBSET_LABELS = {"full": "full set", "in_distribution": "in-distribution", "shifted": "shifted"}


def fmt(value: float | None) -> str:
    """A number for display: ``n/a`` when undefined, fewer decimals as magnitude grows."""
    if value is None or not math.isfinite(value):
        return "n/a"
    magnitude = abs(value)
    return f"{value:.1f}" if magnitude >= 100 else f"{value:.2f}" if magnitude >= 10 else f"{value:.3f}"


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


@dataclass(frozen=True, eq=False)
class RankReplicates:
    """An entry's R-AUC cNLL on one subset, observed and on each scene resample.

    Attributes:
        estimate: R-AUC of cNLL on the subset's requests (each once).
        replicates: (n_resamples,) float64, the same on each scene resample of the leaderboard's seed.
        n_scenes: scenes in the subset.
    """

    estimate: float
    replicates: np.ndarray
    n_scenes: int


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


def _with_interval(value: float | None, interval: Any) -> Estimate:
    """An estimate from a value and an interval given as ``Interval`` or ``{"low", "high"}`` (None: no interval)."""
    if value is None or not math.isfinite(value):
        return Estimate.undefined()
    if interval is None:
        return Estimate(float(value), math.nan, math.nan)
    low, high = (interval["low"], interval["high"]) if isinstance(interval, Mapping) else (interval.low, interval.high)
    return Estimate(float(value), math.nan if low is None else float(low), math.nan if high is None else float(high))


def estimate_cells(entry: ScoredEntry, subset: str, mask: np.ndarray,
                   config: LeaderboardConfig) -> tuple[dict[str, Estimate], RankReplicates | None]:
    """Every column's estimate and 95% scene-bootstrap interval for ``entry`` on one subset.

    Means, R-AUCs and their intervals, F1-AUC and OOD ROC-AUC are read from the entry's evaluation
    record (``subsets.<subset>.metrics.<name>``: computed by :func:`benchmark.evaluate.evaluate` with
    the leaderboard's resamples and seed). The intervals of F1-AUC and OOD ROC-AUC, which the record
    lacks, and the R-AUC cNLL replicates of the paired tests are scored together on the per-request
    table's scene resamples (:func:`benchmark.metrics.scene_resampled_scores`), equal to
    :func:`benchmark.report.intervals.f_auc_interval`, :func:`~benchmark.report.intervals.ood_roc_auc_interval`
    and :func:`benchmark.metrics.paired_bootstrap` with the same settings. A column whose metric the
    evaluation did not produce, or that is undefined on the subset, is NaN.

    Args:
        entry: a scored entry.
        subset: ``"full"``, ``"in_distribution"`` or ``"shifted"``.
        mask: (N,) bool over the entry's per-request rows selecting the subset.
        config: resamples and seed of the intervals.

    Returns:
        column key -> estimate, and the entry's R-AUC cNLL replicates on the subset (None when empty).
    """
    return subset_cells([entry], subset, [mask], config)[0]


def subset_cells(entries: Sequence[ScoredEntry], subset: str, masks: Sequence[np.ndarray],
                 config: LeaderboardConfig) -> list[tuple[dict[str, Estimate], RankReplicates | None]]:
    """:func:`estimate_cells` of several entries on one subset.

    Entries whose subset holds the same scenes in the same order (entries of one leaderboard) share one
    drawing of the resamples. When those scenes first appear in sorted order, the evaluation's scene
    coding (order of first appearance) is :func:`benchmark.metrics.scene_codes`'s, so its resamples are
    these: an entry whose record has the F1-AUC and OOD ROC-AUC intervals and whose cache entry kept its
    R-AUC cNLL replicates is then read, not scored again (the same numbers).
    """
    out: list[tuple[dict[str, Estimate], RankReplicates | None] | None] = [None] * len(entries)
    groups: list[tuple[np.ndarray, list[int]]] = []  # scenes of the subset, the entries that have them
    for k, (entry, mask) in enumerate(zip(entries, masks, strict=True)):
        if not mask.any():
            out[k] = ({c.key: Estimate.undefined() for c in COLUMNS}, None)
            continue
        scenes = entry.per_request["scene_id"].to_numpy()[mask]
        for group_scenes, members in groups:
            if group_scenes.shape == scenes.shape and np.array_equal(group_scenes, scenes):
                members.append(k)
                break
        else:
            groups.append((scenes, [k]))
    for scenes, members in groups:
        ids = np.unique(scenes)
        same_resamples = np.array_equal(pd.unique(scenes), ids)
        todo = []
        for k in members:
            out[k] = _recorded_cells(entries[k], subset, len(ids), config) if same_resamples else None
            if out[k] is None:
                todo.append(k)
        plans = [_plan(entries[k], subset, masks[k]) for k in todo]
        scores = metrics.scene_resampled_scores_of(scenes, [plan[1] for plan in plans], n_resamples=config.n_resamples,
                                                   seed=config.seed) if todo else []
        for k, (f_columns, spec), score in zip(todo, plans, scores, strict=True):
            intervals = {c.key: metrics.finite_percentile_interval(score.f_auc, 0.95) for c in f_columns[:1]}
            for c in f_columns[1:]:  # one F-beta AUC is scored with the others; any further one on its own
                errors, u, _ = _arrays(entries[k], masks[k], c.metric)
                intervals[c.key] = f_auc_interval(errors, u, scenes, n_resamples=config.n_resamples, seed=config.seed)
            ood = metrics.finite_percentile_interval(score.roc_auc, 0.95) if spec["is_ood"] is not None else None
            out[k] = (_fill(entries[k], subset, intervals, ood),
                      RankReplicates(metrics.r_auc(spec["errors"][0], spec["uncertainty"]), score.r_auc[0], len(ids)))
    return out


def _needs(entry: ScoredEntry, subset: str) -> tuple[list[Column], bool]:
    """The F-beta columns an entry has values for on the subset, and whether it has an OOD ROC-AUC cell."""
    record = entry.result["subsets"][subset]
    ood = record.get("ood_roc_auc") is not None and any(
        c.statistic == "ood_roc_auc" and c.subset_only in (None, subset) for c in COLUMNS)
    f_columns = [c for c in COLUMNS if c.statistic == "f_auc" and (record["metrics"].get(c.metric) or {}).get("f_auc")
                 is not None]
    return f_columns, ood


def _plan(entry: ScoredEntry, subset: str, mask: np.ndarray) -> tuple[list[Column], dict[str, Any]]:
    """The F-beta columns an entry has on the subset, and what to score on its resamples."""
    f_columns, ood = _needs(entry, subset)
    cnll, u, _ = _arrays(entry, mask, "cnll")
    spec = {
        "uncertainty": u, "errors": [cnll],
        "is_ood": entry.per_request["is_ood"].to_numpy(bool)[mask] if ood else None,
        "f_errors": _arrays(entry, mask, f_columns[0].metric)[0] if f_columns else None,
    }
    return f_columns, spec


def _recorded_cells(entry: ScoredEntry, subset: str, n_scenes: int,
                    config: LeaderboardConfig) -> tuple[dict[str, Estimate], RankReplicates] | None:
    """The cells and replicates of an entry from its evaluation record and cached replicates, or None when
    they are not there or were computed with other settings than the columns' own."""
    replicates = (entry.replicates or {}).get(subset)
    settings = entry.result.get("config", {})
    wanted = {"n_resamples": config.n_resamples, "seed": config.seed, "confidence": 0.95, "f_threshold": 1.0,
              "f_beta": 1.0}  # what f_auc_interval, ood_roc_auc_interval and paired_rank_test use
    if replicates is None or replicates.shape != (config.n_resamples,) or any(
            settings.get(key) != value for key, value in wanted.items()):
        return None
    record = entry.result["subsets"][subset]
    f_columns, ood = _needs(entry, subset)
    if any(record["metrics"][c.metric].get("f_auc_ci95") is None for c in f_columns) or (
            ood and record.get("ood_roc_auc_ci95") is None):
        return None
    intervals = {c.key: record["metrics"][c.metric]["f_auc_ci95"] for c in f_columns}
    cells = _fill(entry, subset, intervals, record.get("ood_roc_auc_ci95") if ood else None)
    return cells, RankReplicates(float(record["metrics"]["cnll"]["r_auc"]), replicates, n_scenes)


def _fill(entry: ScoredEntry, subset: str, f_intervals: Mapping[str, Any], ood_interval: Any) -> dict[str, Estimate]:
    """Every column's cell: values and mean/R-AUC intervals from the record, the given F-beta intervals
    (column key -> interval) and OOD ROC-AUC interval (None: no OOD cell)."""
    record = entry.result["subsets"][subset]
    cells = {c.key: Estimate.undefined() for c in COLUMNS}
    for c in COLUMNS:
        if c.subset_only is not None and c.subset_only != subset:
            continue
        if c.statistic == "ood_roc_auc":
            if ood_interval is not None:
                cells[c.key] = _with_interval(record["ood_roc_auc"], ood_interval)
            continue
        summary = record["metrics"].get(c.metric)
        if summary is None:
            continue
        if c.statistic == "mean":
            cells[c.key] = _with_interval(summary["mean"], summary.get("ci95"))
        elif c.statistic == "r_auc":
            cells[c.key] = _with_interval(summary["r_auc"], summary.get("r_auc_ci95"))
        elif c.key in f_intervals:
            cells[c.key] = _with_interval(summary["f_auc"], f_intervals[c.key])
    return cells


def paired_test(leader: RankReplicates, entry: RankReplicates, config: LeaderboardConfig) -> PairedTest:
    """Paired scene bootstrap of R-AUC cNLL, ``entry`` minus ``leader``, from their replicates on the same
    resamples: equal to :func:`paired_rank_test` (the same resamples, the same p-value rule)."""
    result = metrics.paired_result("r_auc", entry.estimate, leader.estimate, entry.replicates, leader.replicates,
                                   confidence=0.95, n_scenes=entry.n_scenes, seed=config.seed)
    return PairedTest(float(result.difference), float(result.interval.low), float(result.interval.high),
                      float(result.p_value))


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
