"""What a challenge server is configured with, and where it keeps its state."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from benchmark.leaderboard import LeaderboardConfig

STATE_FOLDER = "server"  # in the challenge folder: the database, the stored files, the score cache


@dataclass(frozen=True)
class ServerConfig:
    """A challenge server's settings.

    Attributes:
        challenge_dir: the folder ``bench challenge prepare`` wrote; the server keeps its state in
            ``<challenge_dir>/server/`` (never served by path).
        ground_truth: the private ground-truth file every submission is scored against.
        database: a SQLAlchemy URL; None: SQLite in ``<challenge_dir>/server/serve.sqlite``.
        workers: scoring processes.
        max_upload_bytes: the largest request body accepted.
        daily_submissions: accepted submissions per team per UTC day.
        daily_bytes: bytes of accepted submissions per team per UTC day.
        leaderboard: the scoring and ranking settings, as ``bench leaderboard``'s.
        poll_s: how often an idle worker looks for a queued submission.
    """

    challenge_dir: Path
    ground_truth: Path
    database: str | None = None
    workers: int = 2
    max_upload_bytes: int = 2 * 2**30  # a 1.7 M-request .npz of 25 modes is about this size
    daily_submissions: int = 5  # the Shifts challenge allowed a few a day
    daily_bytes: int = 10 * 2**30
    leaderboard: LeaderboardConfig = field(default_factory=LeaderboardConfig)
    poll_s: float = 0.5

    @property
    def state_dir(self) -> Path:
        """The server's own folder: the database, ``files/``, ``tmp/`` and ``cache/``."""
        return Path(self.challenge_dir) / STATE_FOLDER

    @property
    def files_dir(self) -> Path:
        """Accepted submissions, by content: ``files/<sha[:2]>/<sha><suffix>``."""
        return self.state_dir / "files"

    @property
    def tmp_dir(self) -> Path:
        """Uploads being received (removed when refused)."""
        return self.state_dir / "tmp"

    @property
    def cache_dir(self) -> Path:
        """The score cache shared with ``bench leaderboard --cache-dir`` (same layout and keys)."""
        return self.state_dir / "cache"

    def database_url(self) -> str:
        """The database's URL (the default SQLite file when none was given)."""
        from benchmark.serve.db import DATABASE_FILE

        return self.database or f"sqlite:///{(self.state_dir / DATABASE_FILE).resolve()}"
