"""Ranking scored entries on each subset, and each entry's paired comparison with its table's leader.

Entries are ordered by the R-AUC of cNLL (lower is better); entries whose R-AUC cNLL is equal (compared
as float64 values) are ordered by mean cNLL, then by minADE, then by entry id (the file name), so that
the order never depends on the order the files were given in (:data:`~benchmark.leaderboard.columns.RANK_ORDER`).
For every entry but the leader of a table, a paired scene bootstrap on the same requests gives the
difference in R-AUC cNLL to the leader, its 95% interval and a two-sided p-value; the gap is called
significant when ``p < alpha``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from benchmark.leaderboard.cells import RankReplicates, paired_rank_test, paired_test, subset_cells
from benchmark.leaderboard.columns import CELL_INPUTS, RANK_ORDER, Estimate
from benchmark.leaderboard.config import LeaderboardConfig
from benchmark.leaderboard.entries import ScoredEntry
from benchmark.leaderboard.parallel import parallel_map
from benchmark.results import SUBSETS, subset_masks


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


def rank_key(cells: Mapping[str, Estimate], entry_id: str) -> tuple[float | str, ...]:
    """The sort key of an entry: :data:`RANK_ORDER`'s values (an undefined one ranks last), then its id."""
    def finite(x: float) -> float:
        return x if math.isfinite(x) else math.inf

    return (*(finite(cells[key].value) for key in RANK_ORDER), entry_id)


def subset_mask(entry: ScoredEntry, subset: str) -> np.ndarray:
    """(N,) bool: the rows of ``entry``'s per-request table in ``subset``."""
    return subset_masks(entry.per_request["is_ood"].to_numpy(bool))[subset]


def _slim(entry: ScoredEntry) -> ScoredEntry:
    """``entry`` with what the cells read, no more (what a worker process is sent): the columns of
    ``CELL_INPUTS``, and its evaluation without the per-request rows."""
    light = replace(entry.result, per_request=entry.result.per_request.iloc[:0])
    columns = [c for c in CELL_INPUTS if c in entry.per_request.columns]
    return replace(entry, result=light, per_request=entry.per_request[columns])


def _subset_cells(entries: Sequence[ScoredEntry], subset: str,
                  config: LeaderboardConfig) -> list[tuple[dict[str, Estimate], RankReplicates | None]]:
    return subset_cells(entries, subset, [subset_mask(e, subset) for e in entries], config)


def _versus(leader: ScoredEntry, entry: ScoredEntry, subset: str, config: LeaderboardConfig,
            replicates: Mapping[str, RankReplicates | None]) -> PairedComparison:
    """The paired test of ``entry`` against ``leader`` on ``subset``, from both entries' R-AUC replicates."""
    lead, other = replicates[leader.entry_id], replicates[entry.entry_id]
    mask = subset_mask(entry, subset)
    if not mask.any():  # no requests in this subset (a ground truth without shifted scenes): nothing to test
        return PairedComparison(math.nan, math.nan, math.nan, math.nan, False)
    if lead is None or other is None:  # the direct paired bootstrap says what is wrong
        test = paired_rank_test(leader, entry, mask, config)
    else:
        test = paired_test(lead, other, config)
    return PairedComparison(test.difference, test.low, test.high, test.p_value, bool(test.p_value < config.alpha))


def rank_entries(entries: Sequence[ScoredEntry], config: LeaderboardConfig,
                 workers: int | None = None) -> dict[str, SubsetTable]:
    """Rank ``entries`` on every subset and test each against its table's leader.

    Every entry's cells and R-AUC cNLL replicates on one subset are computed in one job, all entries on
    the same scene resamples drawn once (one job per subset, in ``workers`` processes); the paired tests
    then only compare replicates.

    Args:
        entries: scored on the same ground truth (same requests in the same order).
        config: resamples, seed and alpha.
        workers: processes for the intervals and paired tests (None: one per CPU); the result does not
            depend on it.

    Returns:
        subset -> ranked table, for ``"full"``, ``"in_distribution"`` and ``"shifted"``.
    """
    ids = [e.entry_id for e in entries]
    slim = [_slim(e) for e in entries]
    per_subset = dict(zip(SUBSETS, parallel_map(_subset_cells, [(slim, s, config) for s in SUBSETS], workers),
                          strict=True))  # the full set in one process, the two halves in the other
    scored = {i: {s: per_subset[s][k] for s in SUBSETS} for k, i in enumerate(ids)}
    cells = {i: {s: scored[i][s][0] for s in SUBSETS} for i in ids}
    ordered = {s: sorted(entries, key=lambda e, s=s: rank_key(cells[e.entry_id][s], e.entry_id)) for s in SUBSETS}
    versus = {(s, e.entry_id): _versus(order[0], e, s, config, {i: scored[i][s][1] for i in ids})
              for s, order in ordered.items() for e in order[1:]}
    tables = {}
    for subset, order in ordered.items():
        mask = subset_mask(entries[0], subset)
        rows = tuple(Row(e.entry_id, rank, cells[e.entry_id][subset], versus.get((subset, e.entry_id)))
                     for rank, e in enumerate(order, start=1))
        scenes = entries[0].per_request["scene_id"].to_numpy()[mask]
        tables[subset] = SubsetTable(subset, int(mask.sum()), int(len(np.unique(scenes))), rows)
    return tables
