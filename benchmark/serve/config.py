"""What a challenge server is configured with (its phases and settings), and where it keeps its state."""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmark.errors import BenchmarkError
from benchmark.leaderboard import LeaderboardConfig

STATE_FOLDER = "server"  # in the challenge folder: the database, the stored files, the score cache
PHASES_FILE = "phases.toml"  # in the challenge folder: the phases, when there are several
PHASE_NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,39}")  # a phase's name is part of its board's URL
DEFAULT_DAILY_SUBMISSIONS = 5  # the Shifts challenge allowed a few a day
DEFAULT_DAILY_BYTES = 10 * 2**30


@dataclass(frozen=True)
class Phase:
    """One phase of a challenge: its own ground truth, board and per-team limits.

    Attributes:
        name: lower-case letters, digits, ``-`` and ``_`` (``development``, ``final``); the board is at
            ``/phases/<name>``.
        ground_truth: the private ground-truth file its submissions are scored against (a development
            phase's is that of the public dev copy, a final phase's that of the eval split).
        daily_submissions: accepted submissions per team per UTC day, in this phase.
        daily_bytes: bytes of accepted submissions per team per UTC day, in this phase.
        open: whether it takes submissions; a closed phase keeps its board.
    """

    name: str
    ground_truth: Path
    daily_submissions: int = DEFAULT_DAILY_SUBMISSIONS
    daily_bytes: int = DEFAULT_DAILY_BYTES
    open: bool = True


@dataclass(frozen=True)
class ServerConfig:
    """A challenge server's settings.

    Attributes:
        challenge_dir: the folder ``bench challenge prepare`` wrote (or the folder holding one such folder
            per phase); the server keeps its state in ``<challenge_dir>/server/`` (never served by path).
        phases: the phases, in order (at least one to serve; none for the admin commands).
        database: a SQLAlchemy URL; None: SQLite in ``<challenge_dir>/server/serve.sqlite``.
        workers: scoring processes.
        max_upload_bytes: the largest request body accepted.
        leaderboard: the scoring and ranking settings, as ``bench leaderboard``'s (every phase's).
        poll_s: how often an idle worker looks for a queued submission.
    """

    challenge_dir: Path
    phases: tuple[Phase, ...] = ()
    database: str | None = None
    workers: int = 2
    max_upload_bytes: int = 2 * 2**30  # a 1.7 M-request .npz of 25 modes is about this size
    leaderboard: LeaderboardConfig = field(default_factory=LeaderboardConfig)
    poll_s: float = 0.5

    def phase(self, name: str | None) -> Phase:
        """The phase called ``name``; None: the current one (the first open phase, else the last).

        Raises:
            BenchmarkError: no such phase (the names listed).
        """
        if name is None:
            return next((p for p in self.phases if p.open), self.phases[-1])
        for phase in self.phases:
            if phase.name == name:
                return phase
        raise BenchmarkError(f"no phase {name!r}; phases: {', '.join(p.name for p in self.phases)}")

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


_PHASE_KEYS = {"name", "ground_truth", "daily_submissions", "daily_mb", "open"}


def _phase(table: Any, where: str, folder: Path) -> Phase:
    if not isinstance(table, dict):
        raise BenchmarkError(f"{where} must be a table ([[phase]]); got {type(table).__name__}")
    unknown = sorted(set(table) - _PHASE_KEYS)
    if unknown:
        raise BenchmarkError(f"{where} has unknown keys {unknown}; expected some of {sorted(_PHASE_KEYS)}")
    name, gt = table.get("name"), table.get("ground_truth")
    if not isinstance(name, str) or not PHASE_NAME.fullmatch(name):
        raise BenchmarkError(f"{where}: name must be 1 to 40 lower-case letters, digits, '-' or '_' (a URL "
                             f"part); got {name!r}")
    if not isinstance(gt, str) or not gt:
        raise BenchmarkError(f"{where} (phase {name!r}): ground_truth must be a file path; got {gt!r}")
    count, megabytes, is_open = (table.get("daily_submissions", DEFAULT_DAILY_SUBMISSIONS),
                                 table.get("daily_mb", DEFAULT_DAILY_BYTES / 1e6), table.get("open", True))
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise BenchmarkError(f"{where} (phase {name!r}): daily_submissions must be an integer >= 0; got {count!r}")
    if isinstance(megabytes, bool) or not isinstance(megabytes, (int, float)) or not math.isfinite(megabytes) \
            or megabytes < 0:
        raise BenchmarkError(f"{where} (phase {name!r}): daily_mb must be a number >= 0; got {megabytes!r}")
    if not isinstance(is_open, bool):
        raise BenchmarkError(f"{where} (phase {name!r}): open must be true or false; got {is_open!r}")
    path = Path(gt).expanduser()
    return Phase(name, path if path.is_absolute() else folder / path, count, int(megabytes * 1e6), is_open)


def load_phases(path: Path) -> tuple[Phase, ...]:
    """The phases of a ``phases.toml``: ``[[phase]]`` tables with ``name``, ``ground_truth`` (relative to the
    file's folder), optional ``daily_submissions``, ``daily_mb`` and ``open``.

    Raises:
        BenchmarkError: the file cannot be read, or a phase is malformed or named twice (the file and the
            phase named).
    """
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise BenchmarkError(f"cannot read the phases file {path}: {error.strerror or error}") from error
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise BenchmarkError(f"the phases file {path} is not valid TOML: {error}") from error
    tables = doc.get("phase")
    if set(doc) - {"phase"} or not isinstance(tables, list) or not tables:
        raise BenchmarkError(f"the phases file {path} must hold one or more [[phase]] tables and nothing else; "
                             f"got keys {sorted(doc)}")
    phases = tuple(_phase(t, f"{path}: phase {i + 1}", path.parent) for i, t in enumerate(tables))
    names = [p.name for p in phases]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise BenchmarkError(f"the phases file {path} names phase {twice[0]!r} more than once")
    return phases
