"""Ranking scored entries on each subset, and each entry's paired comparison with its table's leader.

Entries are ordered by the R-AUC of cNLL (lower is better); entries whose R-AUC cNLL is equal (compared
as float64 values) are ordered by mean cNLL, then by minADE, then by entry id (the file name), so that
the order never depends on the order the files were given in (:data:`~benchmark.leaderboard.columns.RANK_ORDER`).
For every entry but the leader of a table, a paired scene bootstrap on the same requests gives the
difference in R-AUC cNLL to the leader, its 95% interval and a two-sided p-value; the gap is called
significant when ``p < alpha``. It compares the two entries' R-AUC cNLL replicates, which their
evaluations drew on the same scene resamples (the same ground truth, seed and resamples), as
:func:`benchmark.metrics.paired_bootstrap` would draw them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from benchmark import metrics
from benchmark.json_values import json_number
from benchmark.leaderboard.cells import subset_cells
from benchmark.leaderboard.columns import RANK_ORDER, RANKED_METRIC, Estimate
from benchmark.leaderboard.config import LeaderboardConfig
from benchmark.leaderboard.entries import ScoredEntry
from benchmark.results import SUBSETS


@dataclass(frozen=True)
class PairedComparison:
    """An entry against the leader of its table on R-AUC cNLL.

    Attributes:
        difference: entry minus leader (>= 0 for every entry ranked below the leader).
        low: lower end of the 95% paired-bootstrap interval of the difference.
        high: upper end of that interval.
        p_value: two-sided paired-bootstrap p-value of a zero difference.
        significant: ``p_value < alpha``.

    On a subset without requests every figure is NaN and ``significant`` is False.
    """

    difference: float
    low: float
    high: float
    p_value: float
    significant: bool


@dataclass(frozen=True)
class Row:
    """One entry in one subset table.

    Attributes:
        entry_id: which entry.
        rank: 1-based rank within this table.
        cells: column key -> estimate with its 95% interval.
        versus_leader: the paired comparison with this table's leader; None for the leader itself.
    """

    entry_id: str
    rank: int
    cells: Mapping[str, Estimate]
    versus_leader: PairedComparison | None


@dataclass(frozen=True)
class SubsetTable:
    """The ranked table of one subset.

    Attributes:
        subset: ``"full"``, ``"in_distribution"`` or ``"shifted"``.
        n_requests: requests in the subset.
        n_scenes: scenes in the subset.
        rows: in rank order.
    """

    subset: str
    n_requests: int
    n_scenes: int
    rows: tuple[Row, ...]

    def to_json_dict(self) -> dict[str, Any]:
        """The table as ``dataclasses.asdict`` gives it, undefined numbers as None (written directly: a
        board of a thousand entries has fifty thousand cells)."""
        def row(r: Row) -> dict[str, Any]:
            v = r.versus_leader
            return {"entry_id": r.entry_id, "rank": r.rank,
                    "cells": {k: {"value": json_number(e.value), "low": json_number(e.low),
                                  "high": json_number(e.high)} for k, e in r.cells.items()},
                    "versus_leader": None if v is None else {
                        "difference": json_number(v.difference), "low": json_number(v.low),
                        "high": json_number(v.high), "p_value": json_number(v.p_value),
                        "significant": bool(v.significant)}}

        return {"subset": self.subset, "n_requests": int(self.n_requests), "n_scenes": int(self.n_scenes),
                "rows": [row(r) for r in self.rows]}


def rank_key(cells: Mapping[str, Estimate], entry_id: str) -> tuple[float | str, ...]:
    """The sort key of an entry: :data:`RANK_ORDER`'s values (an undefined one ranks last), then its id."""
    def finite(x: float) -> float:
        return x if math.isfinite(x) else math.inf

    return (*(finite(cells[key].value) for key in RANK_ORDER), entry_id)


def versus_leader(leader: ScoredEntry, entry: ScoredEntry, subset: str, config: LeaderboardConfig) -> PairedComparison:
    """The paired scene bootstrap of R-AUC cNLL on ``subset``, ``entry`` minus ``leader``, from their replicates.

    Undefined (NaN, not significant) on a subset without requests, or without replicates (no resamples).
    """
    a, b = leader.result.subsets[subset], entry.result.subsets[subset]
    ours, theirs = (entry.replicates or {}).get(subset), (leader.replicates or {}).get(subset)
    if b.n == 0 or ours is None or theirs is None:
        return PairedComparison(math.nan, math.nan, math.nan, math.nan, False)
    settings = config.evaluation_config()
    test = metrics.paired_result("r_auc", b.metrics[RANKED_METRIC].r_auc, a.metrics[RANKED_METRIC].r_auc, ours,
                                 theirs, confidence=settings.confidence, n_scenes=b.n_scenes, seed=settings.seed)
    return PairedComparison(float(test.difference), float(test.interval.low), float(test.interval.high),
                            float(test.p_value), bool(test.p_value < config.alpha))


def rank_entries(entries: Sequence[ScoredEntry], config: LeaderboardConfig) -> dict[str, SubsetTable]:
    """Rank ``entries`` on every subset and compare each with its table's leader.

    Args:
        entries: scored on the same ground truth with ``config``'s scoring settings.
        config: alpha of the paired comparison (and the resamples the evaluations used).

    Returns:
        subset -> ranked table, for ``"full"``, ``"in_distribution"`` and ``"shifted"``.
    """
    tables = {}
    for subset in SUBSETS:
        cells = {e.entry_id: subset_cells(e.result.subsets[subset]) for e in entries}
        order = sorted(entries, key=lambda e: rank_key(cells[e.entry_id], e.entry_id))
        rows = tuple(Row(e.entry_id, rank, cells[e.entry_id], None if rank == 1 else
                         versus_leader(order[0], e, subset, config)) for rank, e in enumerate(order, start=1))
        record = entries[0].result.subsets[subset]
        tables[subset] = SubsetTable(subset, record.n, record.n_scenes, rows)
    return tables
