"""How each cell of the leaderboard tables and its 95% interval is obtained, and the paired tests.

Cells come from an entry's evaluation (an :class:`~benchmark.results.EvaluationResult`) and its
per-request table; every interval is a scene bootstrap (requests of one scene resampled together) with
the leaderboard's evaluation settings (:meth:`~benchmark.leaderboard.LeaderboardConfig.evaluation_config`:
``n_resamples``, ``seed``, confidence, F-beta threshold and beta), so every entry and every statistic of
a subset sees the same resamples. Paired comparisons are those of
:func:`benchmark.metrics.paired_bootstrap`, computed from each entry's R-AUC cNLL replicates
(:func:`paired_test`), which :func:`estimate_cells` scores on the same resamples as the F1-AUC and OOD
ROC-AUC intervals.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmark import metrics
from benchmark.leaderboard.columns import COLUMNS, RANKED_METRIC, Column, Estimate
from benchmark.leaderboard.config import LeaderboardConfig
from benchmark.leaderboard.entries import ScoredEntry
from benchmark.leaderboard.intervals import f_auc_interval
from benchmark.results import EvaluationConfig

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


def _with_interval(value: float | None, interval: metrics.Interval | None) -> Estimate:
    """An estimate from a value and its interval (None: no interval); undefined where the value is."""
    if value is None or not math.isfinite(value):
        return Estimate.undefined()
    if interval is None:
        return Estimate(float(value), math.nan, math.nan)
    return Estimate(float(value), float(interval.low), float(interval.high))


def _same_resamples(a: EvaluationConfig, b: EvaluationConfig) -> bool:
    """Whether intervals computed under ``a`` and ``b`` are the same: the same resamples, coverage and F-beta."""
    return all(getattr(a, key) == getattr(b, key) for key in ("n_resamples", "seed", "confidence", "f_threshold",
                                                               "f_beta"))


def estimate_cells(entry: ScoredEntry, subset: str, mask: np.ndarray,
                   config: LeaderboardConfig) -> tuple[dict[str, Estimate], RankReplicates | None]:
    """Every column's estimate and 95% scene-bootstrap interval for ``entry`` on one subset.

    Means, R-AUCs and their intervals, F1-AUC and OOD ROC-AUC are read from the entry's evaluation
    (``result.subsets[subset].metrics[name]``: computed by :func:`benchmark.evaluate.evaluate` with the
    leaderboard's settings). The intervals of F1-AUC and OOD ROC-AUC, and the R-AUC cNLL replicates of the
    paired tests, are read from the evaluation and the entry's cached replicates when they are there and
    were computed with the leaderboard's settings; otherwise they are scored together on the per-request
    table's scene resamples (:func:`benchmark.metrics.scene_resampled_scores`), equal to
    :func:`benchmark.leaderboard.intervals.f_auc_interval`,
    :func:`~benchmark.leaderboard.intervals.ood_roc_auc_interval` and
    :func:`benchmark.metrics.paired_bootstrap` with the same settings. A column whose metric the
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
    drawing of the resamples; the evaluation codes the scenes as the resamples here do
    (:func:`benchmark.metrics.scene_codes`), so an entry whose evaluation has the F1-AUC and OOD ROC-AUC
    intervals and whose cache entry kept its R-AUC cNLL replicates is read, not scored again (the same
    numbers).
    """
    settings = config.evaluation_config()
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
        n_scenes = len(np.unique(scenes))
        todo = []
        for k in members:
            out[k] = _recorded_cells(entries[k], subset, n_scenes, settings)
            if out[k] is None:
                todo.append(k)
        plans = [_plan(entries[k], subset, masks[k], settings) for k in todo]
        scores = metrics.scene_resampled_scores_of(scenes, [plan[1] for plan in plans],
                                                   n_resamples=settings.n_resamples, seed=settings.seed) if todo else []
        for k, (f_columns, spec), score in zip(todo, plans, scores, strict=True):
            intervals = {c.key: metrics.finite_percentile_interval(score.f_auc, settings.confidence)
                         for c in f_columns[:1]}
            for c in f_columns[1:]:  # one F-beta AUC is scored with the others; any further one on its own
                errors, u, _ = _arrays(entries[k], masks[k], c.metric)
                intervals[c.key] = f_auc_interval(errors, u, scenes, threshold=settings.f_threshold,
                                                  beta=settings.f_beta, n_resamples=settings.n_resamples,
                                                  confidence=settings.confidence, seed=settings.seed)
            ood = (metrics.finite_percentile_interval(score.roc_auc, settings.confidence)
                   if spec["is_ood"] is not None else None)
            out[k] = (_fill(entries[k], subset, intervals, ood),
                      RankReplicates(metrics.r_auc(spec["errors"][0], spec["uncertainty"]), score.r_auc[0], n_scenes))
    return out


def _needs(entry: ScoredEntry, subset: str) -> tuple[list[Column], bool]:
    """The F-beta columns an entry has values for on the subset, and whether it has an OOD ROC-AUC cell."""
    record = entry.result.subsets[subset]
    ood = record.ood_roc_auc is not None and any(
        c.statistic == "ood_roc_auc" and c.subset_only in (None, subset) for c in COLUMNS)
    f_columns = [c for c in COLUMNS if c.statistic == "f_auc" and c.metric in record.metrics
                 and record.metrics[c.metric].f_auc is not None]
    return f_columns, ood


def _plan(entry: ScoredEntry, subset: str, mask: np.ndarray,
          settings: EvaluationConfig) -> tuple[list[Column], dict[str, Any]]:
    """The F-beta columns an entry has on the subset, and what to score on its resamples."""
    f_columns, ood = _needs(entry, subset)
    errors, u, _ = _arrays(entry, mask, RANKED_METRIC)
    spec = {
        "uncertainty": u, "errors": [errors],
        "is_ood": entry.per_request["is_ood"].to_numpy(bool)[mask] if ood else None,
        "f_errors": _arrays(entry, mask, f_columns[0].metric)[0] if f_columns else None,
        "f_threshold": settings.f_threshold, "f_beta": settings.f_beta,
    }
    return f_columns, spec


def _recorded_cells(entry: ScoredEntry, subset: str, n_scenes: int,
                    settings: EvaluationConfig) -> tuple[dict[str, Estimate], RankReplicates] | None:
    """The cells and replicates of an entry from its evaluation and cached replicates, or None when they are
    not there or were computed with other settings than the columns' own."""
    replicates = (entry.replicates or {}).get(subset)
    if replicates is None or replicates.shape != (settings.n_resamples,) or not _same_resamples(
            entry.result.config, settings):
        return None
    record = entry.result.subsets[subset]
    f_columns, ood = _needs(entry, subset)
    if any(record.metrics[c.metric].f_auc_ci95 is None for c in f_columns) or (
            ood and record.ood_roc_auc_ci95 is None):
        return None
    intervals = {c.key: record.metrics[c.metric].f_auc_ci95 for c in f_columns}
    cells = _fill(entry, subset, intervals, record.ood_roc_auc_ci95 if ood else None)
    return cells, RankReplicates(float(record.metrics[RANKED_METRIC].r_auc), replicates, n_scenes)


def _fill(entry: ScoredEntry, subset: str, f_intervals: Mapping[str, metrics.Interval],
          ood_interval: metrics.Interval | None) -> dict[str, Estimate]:
    """Every column's cell: values and mean/R-AUC intervals from the evaluation, the given F-beta intervals
    (column key -> interval) and OOD ROC-AUC interval (None: no OOD cell)."""
    record = entry.result.subsets[subset]
    cells = {c.key: Estimate.undefined() for c in COLUMNS}
    for c in COLUMNS:
        if c.subset_only is not None and c.subset_only != subset:
            continue
        if c.statistic == "ood_roc_auc":
            if ood_interval is not None:
                cells[c.key] = _with_interval(record.ood_roc_auc, ood_interval)
            continue
        if c.statistic == "value":
            figure = record.set_metrics.get(c.metric)
            cells[c.key] = _with_interval(None if figure is None else figure.value, None)
            continue
        summary = record.metrics.get(c.metric)
        if summary is None:
            continue
        if c.statistic == "mean":
            cells[c.key] = _with_interval(summary.mean, summary.ci95)
        elif c.statistic == "r_auc":
            cells[c.key] = _with_interval(summary.r_auc, summary.r_auc_ci95)
        elif c.key in f_intervals:
            cells[c.key] = _with_interval(summary.f_auc, f_intervals[c.key])
    return cells


def paired_test(leader: RankReplicates, entry: RankReplicates, config: LeaderboardConfig) -> PairedTest:
    """Paired scene bootstrap of R-AUC cNLL, ``entry`` minus ``leader``, from their replicates on the same
    resamples: equal to :func:`paired_rank_test` (the same resamples, the same p-value rule)."""
    settings = config.evaluation_config()
    result = metrics.paired_result("r_auc", entry.estimate, leader.estimate, entry.replicates, leader.replicates,
                                   confidence=settings.confidence, n_scenes=entry.n_scenes, seed=settings.seed)
    return PairedTest(float(result.difference), float(result.interval.low), float(result.interval.high),
                      float(result.p_value))


def paired_rank_test(leader: ScoredEntry, entry: ScoredEntry, mask: np.ndarray,
                     config: LeaderboardConfig) -> PairedTest:
    """Paired scene bootstrap of R-AUC cNLL: ``entry`` minus ``leader``, both on the same resampled scenes."""
    settings = config.evaluation_config()
    values_entry, uncertainty_entry, scenes = _arrays(entry, mask, RANKED_METRIC)
    values_leader, uncertainty_leader, _ = _arrays(leader, mask, RANKED_METRIC)
    result = metrics.paired_bootstrap(
        values_entry, values_leader, scenes, statistic="r_auc", uncertainty_a=uncertainty_entry,
        uncertainty_b=uncertainty_leader, n_resamples=settings.n_resamples, confidence=settings.confidence,
        seed=settings.seed,
    )
    return PairedTest(float(result.difference), float(result.interval.low), float(result.interval.high),
                      float(result.p_value))
