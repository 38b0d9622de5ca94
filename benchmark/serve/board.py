"""A phase's public board: the scored submission each visible team shows there (its best, or the one it
selected), ranked by the leaderboard itself.

Nothing is scored here: every entry is read from the score cache the workers filled (the same entries
``bench leaderboard`` reads for the same files), and :func:`benchmark.leaderboard.build_leaderboard`
ranks them, with its intervals and paired comparisons against the leader. The board is the ranked tables
without the report's shift analysis (whose curves sort each entry's per-request table: a minute at a
thousand entries), so an entry is kept without its per-request table. The record is rebuilt only when the
set of shown submissions changes.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from sqlalchemy import Engine

from benchmark.leaderboard import GroundTruthInfo, Leaderboard, ScoredEntry, build_leaderboard
from benchmark.leaderboard.cache import ScoreCache, cache_key
from benchmark.serve.config import ServerConfig
from benchmark.serve.selection import shown_submissions
from benchmark.text import clean_text


def entry_name(team: str, metadata: dict[str, Any]) -> str:
    """``team`` (the server's name of it, never the file's claim), with the file's method when it gives one."""
    method = str(metadata.get("method", "")).strip()
    return clean_text(f"{team} / {method}" if method else team)


class Board:
    """Builds the :class:`~benchmark.leaderboard.Leaderboard` of the shown submissions and its views (the
    page, the JSON), kept until the shown submissions change.

    Args:
        config: the server's settings (its leaderboard settings and score cache).
        phase: the phase whose submissions it ranks.
        ground_truth: the identity of the phase's ground truth, which the workers score against.
        views: kind -> the function that renders a board (None before any submission is scored).
    """

    def __init__(self, config: ServerConfig, phase: str, ground_truth: GroundTruthInfo,
                 views: Mapping[str, Callable[[Leaderboard | None], str]]) -> None:
        self.config, self.phase, self.ground_truth, self.views = config, phase, ground_truth, dict(views)
        self.cache = ScoreCache(config.cache_dir)
        self._lock = threading.Lock()
        self._kept: tuple[tuple, Leaderboard | None, dict[str, str]] | None = None
        self._scores: dict[str, Any] = {}  # sha256 -> its cached score, read once

    def _current(self, engine: Engine) -> tuple[Leaderboard | None, dict[str, str]]:
        shown = shown_submissions(engine, self.phase)
        key = tuple((row.name, row.id, row.sha256) for row in shown)
        with self._lock:
            if self._kept is None or self._kept[0] != key:
                board = self._build(shown)
                self._kept = (key, board, {kind: render(board) for kind, render in self.views.items()})
                shas = {sha for *_, sha in key}  # the board holds these; no other score is kept
                self._scores = {sha: score for sha, score in self._scores.items() if sha in shas}
            return self._kept[1], self._kept[2]

    def leaderboard(self, engine: Engine) -> Leaderboard | None:
        """The current board, or None before any submission is scored."""
        return self._current(engine)[0]

    def view(self, engine: Engine, kind: str) -> str:
        """The current board rendered as ``kind`` (one of ``views``)."""
        return self._current(engine)[1][kind]

    def refresh(self, engine: Engine) -> None:
        """Build the board and its views now if the shown submissions changed (the server calls this every
        second, so that a request seldom waits for a build)."""
        self._current(engine)

    def _score(self, sha256: str) -> Any:
        if sha256 not in self._scores:
            cached = self.cache.get(cache_key(sha256, self.ground_truth.sha256,
                                              self.config.leaderboard.scoring_config()))
            if cached is None:
                return None
            slim = dataclasses.replace(cached.result, per_request=cached.result.per_request.iloc[:0])
            self._scores[sha256] = dataclasses.replace(cached, result=slim)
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
        return (build_leaderboard(entries, self.ground_truth, self.config.leaderboard, with_shift=False)
                if entries else None)
