"""The leaderboard: it selects, ranks and labels scored entries (rendering them is :mod:`benchmark.report`'s).

``leaderboard(submissions, ground_truth=...)`` collects the submission files, scores each once through
the cache (:func:`benchmark.evaluate.evaluate`, which computes every value, interval, replicate and
breakdown the tables show), ranks them on every subset, compares each entry with its table's leader,
and returns one typed :class:`Leaderboard`. Rooms:

- :mod:`~benchmark.leaderboard.columns`: the columns of the tables and the headline ones, the one
  description the rest follows;
- :mod:`~benchmark.leaderboard.config`: :class:`LeaderboardConfig` and the evaluation it asks for;
- :mod:`~benchmark.leaderboard.collect`, :mod:`~benchmark.leaderboard.cache`,
  :mod:`~benchmark.leaderboard.entries`: submission files, the score cache, scored and rejected entries;
- :mod:`~benchmark.leaderboard.cells`: each cell read from an entry's evaluation;
- :mod:`~benchmark.leaderboard.ranking`: the ranked tables and the paired comparisons;
  :mod:`~benchmark.leaderboard.shift`: the shift analysis; :mod:`~benchmark.leaderboard.board`: the whole
  record and :func:`leaderboard`;
- :mod:`~benchmark.leaderboard.ladder`: every entry on every level of a shift-severity ladder, scored and
  ranked the same way;
- :mod:`~benchmark.leaderboard.published`: the figures published for the real Shifts evaluation set.
"""

from __future__ import annotations

from benchmark.leaderboard.board import LEADERBOARD_SCHEMA_VERSION, Leaderboard, build_leaderboard, leaderboard
from benchmark.leaderboard.collect import DEFAULT_SUBMISSIONS_DIR, SUBMISSION_SUFFIXES, collect_submissions
from benchmark.leaderboard.config import LeaderboardConfig
from benchmark.leaderboard.entries import (
    MAX_REASONS,
    GroundTruthInfo,
    RejectedEntry,
    RejectedSubmissionsError,
    ScoredEntry,
    score_entries,
    score_submission,
)
from benchmark.leaderboard.ranking import PairedComparison, Row, SubsetTable, rank_entries
from benchmark.results import SUBSETS

__all__ = [
    "DEFAULT_SUBMISSIONS_DIR", "LEADERBOARD_SCHEMA_VERSION", "MAX_REASONS", "SUBMISSION_SUFFIXES", "SUBSETS",
    "GroundTruthInfo", "Leaderboard", "LeaderboardConfig", "PairedComparison", "RejectedEntry",
    "RejectedSubmissionsError", "Row", "ScoredEntry", "SubsetTable", "build_leaderboard", "collect_submissions",
    "leaderboard", "rank_entries", "score_entries", "score_submission",
]
