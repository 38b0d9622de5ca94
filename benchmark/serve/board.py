"""The public board: each visible team's best scored submission, ranked by the leaderboard itself.

Nothing is scored here: every entry is read from the score cache the workers filled (the same entries
``bench leaderboard`` reads for the same files), and :func:`benchmark.leaderboard.build_leaderboard`
ranks them, with its intervals and paired comparisons against the leader. The record is rebuilt only
when the set of best submissions changes.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, and_, select

from benchmark.leaderboard import GroundTruthInfo, Leaderboard, ScoredEntry, build_leaderboard
from benchmark.leaderboard.cache import ScoreCache, cache_key
from benchmark.serve.config import ServerConfig
from benchmark.serve.db import submissions, teams
from benchmark.text import clean_text


def best_submissions(engine: Engine) -> list[Any]:
    """(team name, submission id, sha256, suffix, score) of each visible team's best scored submission:
    lowest R-AUC cNLL, the earlier one on a tie; by team name."""
    query = (select(teams.c.name, submissions.c.id, submissions.c.sha256, submissions.c.suffix, submissions.c.score)
             .join(teams, teams.c.id == submissions.c.team_id)
             .where(and_(submissions.c.status == "scored", teams.c.hidden.is_(False)))
             .order_by(teams.c.name, submissions.c.score, submissions.c.id))
    best: dict[str, Any] = {}
    with engine.connect() as db:
        for row in db.execute(query):
            best.setdefault(row.name, row)
    return list(best.values())


def entry_name(team: str, metadata: dict[str, Any]) -> str:
    """``team`` (the server's name of it, never the file's claim), with the file's method when it gives one."""
    method = str(metadata.get("method", "")).strip()
    return clean_text(f"{team} / {method}" if method else team)


class Board:
    """Builds the :class:`~benchmark.leaderboard.Leaderboard` of the best submissions, kept until they change.

    Args:
        config: the server's settings (its leaderboard settings and score cache).
        ground_truth: the identity of the ground truth the workers score against.
    """

    def __init__(self, config: ServerConfig, ground_truth: GroundTruthInfo) -> None:
        self.config, self.ground_truth = config, ground_truth
        self.cache = ScoreCache(config.cache_dir)
        self._lock = threading.Lock()
        self._kept: tuple[tuple, Leaderboard | None, dict[str, str]] = ((), None, {})
        self._scores: dict[str, Any] = {}  # sha256 -> its cached score, read once

    def _current(self, engine: Engine) -> tuple[Leaderboard | None, dict[str, str]]:
        best = best_submissions(engine)
        key = tuple((row.name, row.sha256) for row in best)
        with self._lock:
            if not key or self._kept[0] != key:
                self._kept = (key, self._build(best), {})
                shas = {sha for _, sha in key}  # the board holds these; no other score is kept
                self._scores = {sha: score for sha, score in self._scores.items() if sha in shas}
            return self._kept[1], self._kept[2]

    def leaderboard(self, engine: Engine) -> Leaderboard | None:
        """The current board, or None before any submission is scored."""
        return self._current(engine)[0]

    def rendered(self, engine: Engine, kind: str, render: Callable[[Leaderboard | None], str]) -> str:
        """``render(board)`` of the current board, kept with it under ``kind`` until the best entries change."""
        board, views = self._current(engine)
        if kind not in views:
            views[kind] = render(board)
        return views[kind]

    def _score(self, sha256: str) -> Any:
        if sha256 not in self._scores:
            cached = self.cache.get(cache_key(sha256, self.ground_truth.sha256,
                                              self.config.leaderboard.scoring_config()))
            if cached is None:
                return None
            self._scores[sha256] = cached
        return self._scores[sha256]

    def _build(self, best: list[Any]) -> Leaderboard | None:
        entries = []
        for row in best:
            cached = self._score(row.sha256)
            if cached is None:  # the cache was emptied: `bench serve admin rescore` fills it again
                continue
            entries.append(ScoredEntry(row.name, entry_name(row.name, cached.metadata),
                                       Path(f"submission-{row.id}{row.suffix}"), row.sha256, cached.metadata,
                                       cached.result, cached.replicates))
        return build_leaderboard(entries, self.ground_truth, self.config.leaderboard) if entries else None
