"""Shift analysis: in-distribution vs shifted gaps, retention curves, shifted share, per-tag tables.

Every figure comes from the entries' evaluations: the gaps from the ranked tables' cells, the curves from
:meth:`~benchmark.results.EvaluationResult.retention_curves` and
:meth:`~benchmark.results.EvaluationResult.shifted_share`, the per-tag means from the evaluation's
breakdown and the errors by horizon from its per-horizon metrics. This module selects, samples and labels.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pandas as pd

from benchmark.formats.tags import TRAJECTORY_TAGS
from benchmark.leaderboard.columns import COLUMNS
from benchmark.leaderboard.config import LeaderboardConfig
from benchmark.leaderboard.entries import ScoredEntry
from benchmark.leaderboard.ranking import SubsetTable
from benchmark.metrics import HORIZONS_S
from benchmark.results import SUBSETS

SCENE_TAGS = ("track", "precipitation", "day_time")  # the scene tags (of formats.tags.SCENE_TAG_FIELDS) shown
TAG_METRICS = ("cnll", "min_ade")  # the per-request means shown in every per-tag table (of the breakdown's)
HORIZON_FAMILIES = ("min_ade", "min_fde")  # the per-horizon metrics min_ade_{h}s, min_fde_{h}s

@dataclass(frozen=True)
class Curve:
    """A curve sampled at some retention fractions.

    Attributes:
        retained: fraction of requests retained (1 = none rejected, 0 = all rejected), decreasing.
        value: the curve's value at each fraction.
    """

    retained: tuple[float, ...]
    value: tuple[float, ...]


@dataclass(frozen=True)
class RetentionCurves:
    """The cNLL retention curve of one entry on one subset, with its random and optimal references.

    The curve follows ``benchmark.metrics.retention_curve``: the most uncertain requests are rejected
    first and count as error 0; a point is the sum of retained errors divided by all N requests.
    Random rejection gives the straight line from the mean to 0; the optimal one rejects by error.
    """

    entry_id: str
    subset: str
    submitted: Curve
    random: Curve
    optimal: Curve


@dataclass(frozen=True)
class ShiftedShare:
    """Share of shifted requests among the requests an entry retains, by retention fraction.

    Requests are retained most certain first; requests with equal uncertainty count as their tie
    group's mean (as in the retention curve), so the curve does not depend on input order. A useful
    uncertainty keeps the share below ``overall`` when few requests are retained.
    """

    entry_id: str
    overall: float
    curve: Curve


@dataclass(frozen=True)
class Gap:
    """One metric of one entry: shifted minus in-distribution (positive = worse on shift when lower is better)."""

    entry_id: str
    column: str
    in_distribution: float
    shifted: float
    difference: float


@dataclass(frozen=True)
class TagTable:
    """Per-tag means of one per-request metric for every entry.

    Attributes:
        tag: the tag column (``"track"``) or ``"trajectory"`` for the trajectory-tag table.
        metric: the per-request metric averaged in each cell.
        values: tag values, one table row each.
        counts: requests with each value.
        shifted_counts: shifted requests with each value.
        cells: entry id -> mean per row, None where the row has fewer than ``min_count`` requests.
        min_count: the hiding threshold in force.
    """

    tag: str
    metric: str
    values: tuple[str, ...]
    counts: tuple[int, ...]
    shifted_counts: tuple[int, ...]
    cells: Mapping[str, tuple[float | None, ...]]
    min_count: int


@dataclass(frozen=True)
class HorizonErrors:
    """Mean displacement at each horizon (extension columns ``min_fde_{h}s``), per entry and subset."""

    entry_id: str
    subset: str
    metric: str
    horizons_s: tuple[float, ...]
    value: tuple[float, ...]


@dataclass(frozen=True)
class ShiftAnalysis:
    """Everything of the shift section of a report."""

    gaps: tuple[Gap, ...]
    retention: tuple[RetentionCurves, ...]
    shifted_share: tuple[ShiftedShare, ...]
    tags: tuple[TagTable, ...]
    horizons: tuple[HorizonErrors, ...]

    def to_json_dict(self) -> dict[str, Any]:
        """Plain dict of every part."""
        return {name: [asdict(x) for x in getattr(self, name)] for name in
                ("gaps", "retention", "shifted_share", "tags", "horizons")}


def _sample(points: np.ndarray, n_keep: int) -> Curve:
    """Keep ``n_keep`` evenly spaced points of an (N + 1,) curve indexed by requests rejected."""
    n = len(points) - 1
    index = np.unique(np.round(np.linspace(0, n, min(n_keep, n + 1))).astype(int))
    return Curve(tuple(((n - index) / max(n, 1)).tolist()), tuple(points[index].astype(float).tolist()))


def retention_curves(entry: ScoredEntry, subset: str, n_keep: int) -> RetentionCurves:
    """The cNLL retention curves of ``entry`` on ``subset``, sampled at ``n_keep`` points."""
    curves = entry.result.retention_curves(subset, "cnll")
    return RetentionCurves(entry.entry_id, subset, _sample(curves.submitted, n_keep), _sample(curves.random, n_keep),
                           _sample(curves.optimal, n_keep))


def shifted_share(entry: ScoredEntry, n_keep: int) -> ShiftedShare:
    """The share of shifted requests among the retained ones, sampled; the point with nothing retained left out."""
    share = entry.result.shifted_share()
    curve = _sample(share, n_keep)
    return ShiftedShare(entry.entry_id, float(share[0]),
                        Curve(curve.retained[:-1], curve.value[:-1]) if curve.retained[-1] == 0 else curve)


def shift_gaps(tables: Mapping[str, SubsetTable]) -> tuple[Gap, ...]:
    """Shifted minus in-distribution value of every column defined on both subsets."""
    inside = {row.entry_id: row.cells for row in tables["in_distribution"].rows}
    shifted = {row.entry_id: row.cells for row in tables["shifted"].rows}
    gaps = []
    for row in tables["full"].rows:
        for column in COLUMNS:
            if column.subset_only is None:
                a, b = inside[row.entry_id][column.key].value, shifted[row.entry_id][column.key].value
                gaps.append(Gap(row.entry_id, column.key, a, b, b - a))
    return tuple(gaps)


def _by_text(breakdown: pd.DataFrame) -> pd.DataFrame:
    """The breakdown indexed by (tag, value) as text: a fresh evaluation's values and a cached one's agree."""
    return breakdown.set_axis(pd.MultiIndex.from_tuples([(str(t), str(v)) for t, v in breakdown.index]))


def _tag_rows(breakdown: pd.DataFrame) -> dict[str, list[tuple[str, tuple[str, str]]]]:
    """Table tag -> (value shown, breakdown row) of every scene-tag value and trajectory tag present."""
    rows: dict[str, list[tuple[str, tuple[str, str]]]] = {}
    for tag in SCENE_TAGS:
        values = sorted(value for t, value in breakdown.index if t == tag)
        if values:
            rows[tag] = [(value, (tag, value)) for value in values]
    trajectory = [(tag, (tag, "True")) for tag in TRAJECTORY_TAGS if (tag, "True") in breakdown.index]
    if trajectory:
        rows["trajectory"] = trajectory
    return rows


def tag_tables(entries: Sequence[ScoredEntry], min_count: int) -> tuple[TagTable, ...]:
    """Per scene-tag value and per trajectory tag: counts and each entry's mean of ``TAG_METRICS``, from
    the evaluations' breakdowns. Cells of a row with fewer than ``min_count`` requests are hidden (None);
    the counts stay visible."""
    if entries[0].result.breakdown is None:
        return ()
    frames = {e.entry_id: _by_text(e.result.breakdown) for e in entries}
    first = frames[entries[0].entry_id]
    tables = []
    for tag, rows in _tag_rows(first).items():
        counts = tuple(int(first.loc[key, "n"]) for _, key in rows)
        shifted = tuple(int(first.loc[key, "n_shifted"]) for _, key in rows)
        for metric in TAG_METRICS:
            cells = {entry_id: tuple(float(frame.loc[key, f"{metric}_mean"]) if count >= min_count else None
                                     for (_, key), count in zip(rows, counts, strict=True))
                     for entry_id, frame in frames.items()}
            tables.append(TagTable(tag, metric, tuple(v for v, _ in rows), counts, shifted, cells, min_count))
    return tuple(tables)


def horizon_errors(entry: ScoredEntry, subset: str) -> tuple[HorizonErrors, ...]:
    """The mean of each per-horizon metric family the evaluation has, by horizon."""
    summaries = entry.result.subsets[subset].metrics
    out = []
    for family in HORIZON_FAMILIES:
        horizons = [h for h in HORIZONS_S if f"{family}_{h}s" in summaries]
        if horizons:
            means = tuple(float(summaries[f"{family}_{h}s"].mean) for h in horizons)
            out.append(HorizonErrors(entry.entry_id, subset, family, tuple(float(h) for h in horizons), means))
    return tuple(out)


def shift_analysis(entries: Sequence[ScoredEntry], tables: Mapping[str, SubsetTable],
                   config: LeaderboardConfig) -> ShiftAnalysis:
    """The whole shift section for ranked ``entries``."""
    retention, horizons = [], []
    for entry in entries:
        for subset in SUBSETS:
            if entry.result.subsets[subset].n:
                retention.append(retention_curves(entry, subset, config.curve_points))
                horizons += horizon_errors(entry, subset)
    return ShiftAnalysis(
        gaps=shift_gaps(tables),
        retention=tuple(retention),
        shifted_share=tuple(shifted_share(e, config.curve_points) for e in entries),
        tags=tag_tables(entries, config.min_tag_count),
        horizons=tuple(horizons),
    )
