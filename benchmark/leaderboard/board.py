"""The leaderboard record: collect submissions, score each once, rank, and compare every entry with the leader.

Ranking follows the Shifts challenge: entries are ordered by the R-AUC of cNLL on the full
evaluation set (in-distribution and shifted requests together), lower is better; the tie rule and the
paired comparison with the leader are :mod:`benchmark.leaderboard.ranking`'s. The in-distribution and
shifted tables are ranked the same way on their own subset.

A submission that cannot be scored (unreadable, truncated, empty, or failing the checker) does not stop
the others: it is kept as a :class:`~benchmark.leaderboard.entries.RejectedEntry` with every reason, the
valid entries are ranked without it, and every output lists it. ``strict=True`` raises
:class:`~benchmark.leaderboard.entries.RejectedSubmissionsError` instead.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from benchmark.errors import BenchmarkError
from benchmark.json_values import json_safe
from benchmark.leaderboard.cache import DEFAULT_CACHE_DIR, ScoreCache
from benchmark.leaderboard.collect import collect_submissions
from benchmark.leaderboard.columns import COLUMNS, COLUMNS_BY_KEY, RANK_COLUMN
from benchmark.leaderboard.config import LeaderboardConfig
from benchmark.leaderboard.entries import (
    GroundTruthInfo,
    RejectedEntry,
    RejectedSubmissionsError,
    ScoredEntry,
    score_entries,
)
from benchmark.leaderboard.published import PUBLISHED_CAVEAT, PUBLISHED_RESULTS
from benchmark.leaderboard.ranking import SubsetTable, rank_entries
from benchmark.leaderboard.shift import ShiftAnalysis, shift_analysis
from benchmark.provenance import provenance

LEADERBOARD_SCHEMA_VERSION = 1


@dataclass(frozen=True, eq=False)
class Leaderboard:
    """Everything the tables and the report show, as one typed record.

    Attributes:
        entries: every scored entry, in overall rank order.
        tables: subset -> ranked table.
        shift: the in-distribution vs shifted analysis, curves and per-tag tables; None on a board built
            without it (the challenge server's: its cost grows with every entry's requests).
        ground_truth: the ground truth's identity.
        config: the leaderboard configuration.
        rejected: the submissions that could not be scored, in the order given; not ranked.
        provenance: schema/package version and git commit of the code that built it.
        schema_version: of this record's JSON form.
    """

    entries: tuple[ScoredEntry, ...]
    tables: Mapping[str, SubsetTable]
    shift: ShiftAnalysis | None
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
        ranked = COLUMNS_BY_KEY[RANK_COLUMN]
        record = json_safe(
            {
                "schema_version": self.schema_version,
                **{k: v for k, v in self.provenance.items() if k != "schema_version"},
                "config": {**asdict(self.config), "evaluate": self.config.scoring_config()},
                "ground_truth": asdict(self.ground_truth),
                "ranking": {"metric": ranked.metric, "statistic": ranked.statistic, "subset": "full",
                            "lower_is_better": ranked.lower_is_better},
                "columns": [asdict(c) for c in COLUMNS],
                "entries": [
                    {
                        "entry_id": e.entry_id,
                        "name": e.name,
                        "file": e.path.name,
                        "sha256": e.sha256,
                        "metadata": dict(e.metadata),
                        "n_requests": e.result.subsets["full"].n,
                    }
                    for e in self.entries
                ],
                "rejected": [
                    {"entry_id": r.entry_id, "file": r.path.name, "sha256": r.sha256, "reasons": list(r.reasons)}
                    for r in self.rejected
                ],
                "shift": None if self.shift is None else self.shift.to_json_dict(),
                "published": {
                    "caveat": PUBLISHED_CAVEAT,
                    "rows": [asdict(r) for r in PUBLISHED_RESULTS],
                },
            }
        )
        tables = {s: t.to_json_dict() for s, t in self.tables.items()}  # already JSON-safe
        return {**{k: v for k, v in record.items() if k not in ("shift", "published")}, "tables": tables,
                "shift": record["shift"], "published": record["published"]}


def build_leaderboard(entries: Iterable[ScoredEntry], ground_truth: GroundTruthInfo,
                      config: LeaderboardConfig = LeaderboardConfig(),
                      rejected: Sequence[RejectedEntry] = (), with_shift: bool = True) -> Leaderboard:
    """Rank scored entries and select the shift analysis from their evaluations.

    Args:
        entries: at least one, all scored against ``ground_truth`` with ``config``'s scoring settings.
        ground_truth: identity of the ground truth.
        config: the leaderboard configuration.
        rejected: submissions that could not be scored, kept on the record to be listed.
        with_shift: also select the shift analysis (its curves sort every entry's per-request table);
            False leaves ``shift`` None and needs no per-request table.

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
    tables = rank_entries(entries, config)
    by_id = {e.entry_id: e for e in entries}
    ranked = tuple(by_id[row.entry_id] for row in tables["full"].rows)
    shift = shift_analysis(ranked, tables, config) if with_shift else None
    return Leaderboard(ranked, tables, shift, ground_truth, config, tuple(rejected))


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
        workers: processes for scoring (None: one per CPU); results do not depend on it.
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
    return build_leaderboard(entries, info, config, rejected)
