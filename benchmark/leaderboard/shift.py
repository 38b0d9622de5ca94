"""Shift analysis: in-distribution vs shifted gaps, retention curves, shifted share, per-tag tables.

All of it is computed from the per-request tables of scored entries (one row per request, the same
requests in the same order for every entry) and from the ranked subset tables.
"""

from __future__ import annotations

import math
import re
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
from benchmark.metrics import retention_curve
from benchmark.results import subset_masks

SCENE_TAGS = ("track", "precipitation", "day_time")  # the scene tags (of formats.tags.SCENE_TAG_FIELDS) shown
TAG_METRICS = ("cnll", "min_ade")  # the per-request means shown in every per-tag table
_HORIZON_COLUMN = re.compile(r"^(min_ade|min_fde)_(\d+(?:\.\d+)?)s$")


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


def retention_curves(entry: ScoredEntry, subset: str, mask: np.ndarray, n_keep: int) -> RetentionCurves:
    """cNLL retention curve of ``entry`` on the requests selected by ``mask``, with references."""
    errors = entry.per_request["cnll"].to_numpy(np.float64)[mask]
    uncertainty = entry.per_request["uncertainty"].to_numpy(np.float64)[mask]
    n = len(errors)
    submitted = np.asarray(retention_curve(errors, uncertainty), dtype=np.float64)
    optimal = np.asarray(retention_curve(errors, errors), dtype=np.float64)
    random = errors.mean() * (n - np.arange(n + 1)) / max(n, 1) if n else np.zeros(1)
    return RetentionCurves(entry.entry_id, subset, _sample(submitted, n_keep), _sample(random, n_keep),
                           _sample(optimal, n_keep))


def shifted_share(entry: ScoredEntry, n_keep: int) -> ShiftedShare:
    """Share of shifted requests among the retained ones, most certain retained first (ties grouped)."""
    uncertainty = entry.per_request["uncertainty"].to_numpy(np.float64)
    is_ood = entry.per_request["is_ood"].to_numpy(np.float64)
    order = np.argsort(uncertainty, kind="stable")
    _, group, sizes = np.unique(uncertainty[order], return_inverse=True, return_counts=True)
    grouped = (np.bincount(group, weights=is_ood[order]) / sizes)[group]
    n = len(grouped)
    retained = np.arange(n, 0, -1)  # point j: n - j most certain requests retained
    share = np.append(np.cumsum(grouped)[retained - 1] / retained, np.nan)
    curve = _sample(share, n_keep)
    return ShiftedShare(entry.entry_id, float(is_ood.mean()) if n else math.nan,
                        Curve(curve.retained[:-1], curve.value[:-1]) if curve.retained[-1] == 0 else curve)


def shift_gaps(tables: Mapping[str, SubsetTable]) -> tuple[Gap, ...]:
    """Shifted minus in-distribution value of every column defined on both subsets."""
    inside = {row.entry_id: row.cells for row in tables["in_distribution"].rows}
    gaps = []
    for row in tables["full"].rows:
        shifted = {r.entry_id: r.cells for r in tables["shifted"].rows}[row.entry_id]
        for column in COLUMNS:
            if column.subset_only is not None:
                continue
            a, b = inside[row.entry_id][column.key].value, shifted[column.key].value
            gaps.append(Gap(row.entry_id, column.key, a, b, b - a))
    return tuple(gaps)


def _tag_column(per_request: pd.DataFrame, tag: str) -> str | None:
    """The column of ``tag``: ``tag_<tag>`` as :func:`benchmark.evaluate.evaluate` names it, or ``<tag>``."""
    return next((c for c in (f"tag_{tag}", tag) if c in per_request.columns), None)


def _tag_rows(per_request: pd.DataFrame) -> list[tuple[str, str, np.ndarray]]:
    """(tag, value, mask) for every scene-tag value and every trajectory tag present."""
    rows = []
    for tag in SCENE_TAGS:
        if (name := _tag_column(per_request, tag)) is not None:
            column = per_request[name].astype(str).to_numpy()
            rows += [(tag, value, column == value) for value in sorted(set(column))]
    for tag in TRAJECTORY_TAGS:
        if (name := _tag_column(per_request, tag)) is not None:
            rows.append(("trajectory", tag, per_request[name].to_numpy(bool)))
    return rows


def tag_tables(entries: Sequence[ScoredEntry], min_count: int) -> tuple[TagTable, ...]:
    """Per scene-tag value and per trajectory tag: counts and each entry's mean of ``TAG_METRICS``.

    Cells of a row with fewer than ``min_count`` requests are hidden (None); the counts stay visible.
    """
    rows = _tag_rows(entries[0].per_request)
    is_ood = entries[0].per_request["is_ood"].to_numpy(bool)
    tables = []
    for tag in dict.fromkeys(tag for tag, _, _ in rows):
        selected = [(value, mask) for t, value, mask in rows if t == tag]
        counts = tuple(int(mask.sum()) for _, mask in selected)
        shifted = tuple(int((mask & is_ood).sum()) for _, mask in selected)
        for metric in TAG_METRICS:
            cells = {}
            for entry in entries:
                values = entry.per_request[metric].to_numpy(np.float64)
                cells[entry.entry_id] = tuple(
                    float(values[mask].mean()) if count >= min_count else None
                    for (_, mask), count in zip(selected, counts, strict=True)
                )
            tables.append(TagTable(tag, metric, tuple(v for v, _ in selected), counts, shifted, cells, min_count))
    return tuple(tables)


def horizon_errors(entry: ScoredEntry, subset: str, mask: np.ndarray) -> tuple[HorizonErrors, ...]:
    """Mean of each ``min_ade_{h}s`` / ``min_fde_{h}s`` column family present, by horizon."""
    families: dict[str, list[tuple[float, str]]] = {}
    for name in entry.per_request.columns:
        if match := _HORIZON_COLUMN.match(str(name)):
            families.setdefault(match.group(1), []).append((float(match.group(2)), str(name)))
    out = []
    for metric, columns in sorted(families.items()):
        columns.sort()
        means = tuple(float(entry.per_request[c].to_numpy(np.float64)[mask].mean()) for _, c in columns)
        out.append(HorizonErrors(entry.entry_id, subset, metric, tuple(h for h, _ in columns), means))
    return tuple(out)


def shift_analysis(entries: Sequence[ScoredEntry], tables: Mapping[str, SubsetTable],
                   config: LeaderboardConfig) -> ShiftAnalysis:
    """The whole shift section for ranked ``entries``."""
    masks = subset_masks(entries[0].per_request["is_ood"].to_numpy(bool))
    retention, horizons = [], []
    for entry in entries:
        for subset, mask in masks.items():
            if mask.any():
                retention.append(retention_curves(entry, subset, mask, config.curve_points))
                horizons += horizon_errors(entry, subset, mask)
    return ShiftAnalysis(
        gaps=shift_gaps(tables),
        retention=tuple(retention),
        shifted_share=tuple(shifted_share(e, config.curve_points) for e in entries),
        tags=tag_tables(entries, config.min_tag_count),
        horizons=tuple(horizons),
    )
