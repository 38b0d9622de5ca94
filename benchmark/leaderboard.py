"""The leaderboard: collect submissions, score each once, rank, and compare every entry with the leader.

Ranking follows the Shifts challenge: entries are ordered by the R-AUC of cNLL on the full
evaluation set (in-distribution and shifted requests together), lower is better. Tie rule: entries
whose R-AUC cNLL is equal (compared as float64 values) are ordered by mean cNLL, then by minADE, then
by entry id (the file name), so that the order never depends on the order the files were given in.
The in-distribution and shifted tables are ranked the same way on their own subset.

For every entry but the leader of a table, a paired scene bootstrap on the same requests (the same
resampled scenes for both entries) gives the difference in R-AUC cNLL to the leader, its 95% interval
and a two-sided p-value; the gap is called significant when ``p < alpha``.

A submission that cannot be scored (unreadable, truncated, empty, or failing the checker) does not stop
the others: it is kept as a :class:`RejectedEntry` with every reason, the valid entries are ranked
without it, and every output lists it. ``strict=True`` raises :class:`RejectedSubmissionsError` instead.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmark.errors import BenchmarkError
from benchmark.provenance import provenance
from benchmark.report.cache import DEFAULT_CACHE_DIR, ScoreCache
from benchmark.report.collect import DEFAULT_SUBMISSIONS_DIR, SUBMISSION_SUFFIXES, collect_submissions, json_safe
from benchmark.report.columns import (
    COLUMNS,
    RANK_COLUMN,
    Estimate,
    RankReplicates,
    paired_rank_test,
    paired_test,
    subset_cells,
)
from benchmark.report.entries import (
    MAX_REASONS,
    GroundTruthInfo,
    RejectedEntry,
    RejectedSubmissionsError,
    ScoredEntry,
    score_entries,
    score_submission,
)
from benchmark.report.parallel import parallel_map
from benchmark.report.published import PUBLISHED_CAVEAT, PUBLISHED_RESULTS
from benchmark.report.shift import ShiftAnalysis, shift_analysis

LEADERBOARD_SCHEMA_VERSION = 1
SUBSETS = ("full", "in_distribution", "shifted")
__all__ = [  # with the entry types and scoring of benchmark.report.entries, re-exported
    "DEFAULT_SUBMISSIONS_DIR", "LEADERBOARD_SCHEMA_VERSION", "MAX_REASONS", "SUBMISSION_SUFFIXES", "SUBSETS",
    "GroundTruthInfo", "Leaderboard", "LeaderboardConfig", "PairedComparison", "RejectedEntry",
    "RejectedSubmissionsError", "Row", "ScoredEntry", "SubsetTable", "build_leaderboard", "leaderboard",
    "rank_entries", "score_entries", "score_submission",
]


@dataclass(frozen=True)
class LeaderboardConfig:
    """How a leaderboard is scored and compared.

    Attributes:
        n_resamples: scene-bootstrap resamples for every interval and every paired test.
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

    def scoring_config(self) -> dict[str, Any]:
        """The ``evaluate`` options of a leaderboard entry (they are part of its cache key)."""
        # R-AUC intervals for both ranked R-AUC columns; F-beta for the F1-AUC column only. The F1-AUC and
        # OOD ROC-AUC intervals are the columns' own when the evaluation's resamples are the leaderboard's
        # (benchmark.report.columns.subset_cells); otherwise the columns compute them again.
        return {"n_resamples": self.n_resamples, "seed": self.seed, "r_auc_intervals": ["cnll", "weighted_ade"],
                "f_metrics": ["weighted_ade"], "f_auc_intervals": ["weighted_ade"], "ood_interval": True}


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


@dataclass(frozen=True, eq=False)
class Leaderboard:
    """Everything the tables and the report show, as one typed record.

    Attributes:
        entries: every scored entry, in overall rank order.
        tables: subset -> ranked table.
        shift: the in-distribution vs shifted analysis, curves and per-tag tables.
        ground_truth: the ground truth's identity.
        config: the leaderboard configuration.
        rejected: the submissions that could not be scored, in the order given; not ranked.
        provenance: schema/package version and git commit of the code that built it.
        schema_version: of this record's JSON form.
    """

    entries: tuple[ScoredEntry, ...]
    tables: Mapping[str, SubsetTable]
    shift: ShiftAnalysis
    ground_truth: GroundTruthInfo
    config: LeaderboardConfig
    rejected: tuple[RejectedEntry, ...] = ()
    provenance: Mapping[str, Any] = field(default_factory=provenance)
    schema_version: int = LEADERBOARD_SCHEMA_VERSION

    def entry(self, entry_id: str) -> ScoredEntry:
        """The entry called ``entry_id``."""
        for entry in self.entries:
            if entry.entry_id == entry_id:
                return entry
        raise BenchmarkError(f"no entry {entry_id!r} in the leaderboard; entries: {[e.entry_id for e in self.entries]}")

    def to_json_dict(self) -> dict[str, Any]:
        """A JSON-able dict of the whole record (NaN written as null)."""
        return json_safe(
            {
                "schema_version": self.schema_version,
                **{k: v for k, v in self.provenance.items() if k != "schema_version"},
                "config": {**asdict(self.config), "evaluate": self.config.scoring_config()},
                "ground_truth": asdict(self.ground_truth),
                "ranking": {"metric": "cnll", "statistic": "r_auc", "subset": "full", "lower_is_better": True},
                "columns": [asdict(c) for c in COLUMNS],
                "entries": [
                    {
                        "entry_id": e.entry_id,
                        "name": e.name,
                        "file": e.path.name,
                        "sha256": e.sha256,
                        "metadata": dict(e.metadata),
                        "n_requests": int(len(e.per_request)),
                    }
                    for e in self.entries
                ],
                "rejected": [
                    {"entry_id": r.entry_id, "file": r.path.name, "sha256": r.sha256, "reasons": list(r.reasons)}
                    for r in self.rejected
                ],
                "tables": {s: asdict(t) for s, t in self.tables.items()},
                "shift": self.shift.to_json_dict(),
                "published": {
                    "caveat": PUBLISHED_CAVEAT,
                    "rows": [asdict(r) for r in PUBLISHED_RESULTS],
                },
            }
        )


def _rank_key(cells: Mapping[str, Estimate], entry_id: str) -> tuple[float, float, float, str]:
    def finite(x: float) -> float:  # an undefined value ranks last
        return x if math.isfinite(x) else math.inf

    return (finite(cells[RANK_COLUMN].value), finite(cells["cnll"].value), finite(cells["min_ade"].value), entry_id)


def _subset_mask(per_request: pd.DataFrame, subset: str) -> np.ndarray:
    is_ood = per_request["is_ood"].to_numpy(bool)
    return {"full": np.ones_like(is_ood), "in_distribution": ~is_ood, "shifted": is_ood}[subset]


_CELL_COLUMNS = ("scene_id", "is_ood", "uncertainty", "cnll", "weighted_ade")  # what estimate_cells reads


def _slim(entry: ScoredEntry, columns: Sequence[str]) -> ScoredEntry:
    """``entry`` with only ``columns`` of its table: what a worker process is sent."""
    return replace(entry, per_request=entry.per_request[[c for c in columns if c in entry.per_request.columns]])


def _subset_cells(entries: Sequence[ScoredEntry], subset: str,
                  config: LeaderboardConfig) -> list[tuple[dict[str, Estimate], RankReplicates | None]]:
    return subset_cells(entries, subset, [_subset_mask(e.per_request, subset) for e in entries], config)


def _versus(leader: ScoredEntry, entry: ScoredEntry, subset: str, config: LeaderboardConfig,
            replicates: Mapping[str, RankReplicates | None]) -> PairedComparison:
    """The paired test of ``entry`` against ``leader`` on ``subset``, from both entries' R-AUC replicates."""
    lead, other = replicates[leader.entry_id], replicates[entry.entry_id]
    mask = _subset_mask(entry.per_request, subset)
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
    slim = [_slim(e, _CELL_COLUMNS) for e in entries]
    per_subset = dict(zip(SUBSETS, parallel_map(_subset_cells, [(slim, s, config) for s in SUBSETS], workers),
                          strict=True))  # the full set in one process, the two halves in the other
    scored = {i: {s: per_subset[s][k] for s in SUBSETS} for k, i in enumerate(ids)}
    cells = {i: {s: scored[i][s][0] for s in SUBSETS} for i in ids}
    ordered = {s: sorted(entries, key=lambda e, s=s: _rank_key(cells[e.entry_id][s], e.entry_id)) for s in SUBSETS}
    versus = {(s, e.entry_id): _versus(order[0], e, s, config, {i: scored[i][s][1] for i in ids})
              for s, order in ordered.items() for e in order[1:]}
    tables = {}
    for subset, order in ordered.items():
        mask = _subset_mask(entries[0].per_request, subset)
        rows = tuple(Row(e.entry_id, rank, cells[e.entry_id][subset], versus.get((subset, e.entry_id)))
                     for rank, e in enumerate(order, start=1))
        scenes = entries[0].per_request["scene_id"].to_numpy()[mask]
        tables[subset] = SubsetTable(subset, int(mask.sum()), int(len(np.unique(scenes))), rows)
    return tables


def build_leaderboard(entries: Iterable[ScoredEntry], ground_truth: GroundTruthInfo,
                      config: LeaderboardConfig = LeaderboardConfig(), workers: int | None = None,
                      rejected: Sequence[RejectedEntry] = ()) -> Leaderboard:
    """Rank scored entries and compute the shift analysis.

    Args:
        entries: at least one, all scored against ``ground_truth``.
        ground_truth: identity of the ground truth.
        config: the leaderboard configuration.
        workers: processes for the per-entry work (None: one per CPU).
        rejected: submissions that could not be scored, kept on the record to be listed.

    Raises:
        RejectedSubmissionsError: no entry to rank, but some submissions were rejected (listing them).
        BenchmarkError: no entry at all.
    """
    entries = list(entries)
    if not entries:
        if rejected:
            raise RejectedSubmissionsError(f"no submission could be scored: all {len(rejected)} were rejected",
                                           rejected, len(rejected))
        raise BenchmarkError("a leaderboard needs at least one scored submission; got none")
    tables = rank_entries(entries, config, workers)
    by_id = {e.entry_id: e for e in entries}
    ranked = tuple(by_id[row.entry_id] for row in tables["full"].rows)
    return Leaderboard(ranked, tables, shift_analysis(ranked, tables, config), ground_truth, config, tuple(rejected))


def leaderboard(submissions: Sequence[str | Path] = (), *, ground_truth: str | Path,
                config: LeaderboardConfig = LeaderboardConfig(),
                cache_dir: str | Path | None = DEFAULT_CACHE_DIR, workers: int | None = None,
                strict: bool = False) -> Leaderboard:
    """Collect, score (cached) and rank submissions against one ground truth: the ``bench leaderboard`` call.

    A submission that cannot be scored is rejected: the others are ranked, and the board's ``rejected``
    lists it with every reason.

    Args:
        submissions: files and folders; empty means ``submissions/``.
        ground_truth: the ground-truth file.
        config: the leaderboard configuration.
        cache_dir: where scored entries are cached; None disables the cache.
        workers: processes for scoring and intervals (None: one per CPU); results do not depend on it.
        strict: raise instead of ranking when any submission is rejected.

    Raises:
        RejectedSubmissionsError: every submission was rejected, or ``strict`` and at least one was; the
            error lists each with its reasons.
        BenchmarkError: a submission path or the ground truth is missing or invalid.
    """
    paths = collect_submissions(submissions)
    cache = ScoreCache(cache_dir) if cache_dir is not None else None
    entries, rejected, info = score_entries(paths, ground_truth, config, cache, workers)
    if strict and rejected:
        raise RejectedSubmissionsError(f"{len(rejected)} of {len(paths)} submissions rejected; nothing ranked (strict)",
                                       rejected, len(paths))
    return build_leaderboard(entries, info, config, workers, rejected)
