"""Accepting a submission to a phase: the team's daily limits there, the checker's verdict on the received
file against the phase's ground truth, its row.

A file the checker rejects gets a ``rejected`` row with every reason (it is not kept and does not count
against the limits); one it accepts is stored by content and then gets a ``queued`` row, in that order,
so that no row ever names a file that is not on disk.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, and_, func, insert, select

from benchmark.errors import BenchmarkError
from benchmark.formats import GroundTruth
from benchmark.formats.limits import size_text
from benchmark.serve.config import Phase, ServerConfig
from benchmark.serve.db import submissions
from benchmark.serve.teams import Team
from benchmark.serve.uploads import Upload, UploadError, store


class LimitError(UploadError):
    """A team's daily limit is reached (HTTP 429); ``reset_at`` is when it resets (Unix seconds)."""

    def __init__(self, message: str, reset_at: float) -> None:
        self.reset_at = reset_at
        super().__init__(429, message)


@dataclass(frozen=True)
class Accepted:
    """The answer to an upload: the row's id, its status (queued or rejected), its phase and the checker's
    reasons."""

    submission_id: int
    status: str
    sha256: str
    phase: str
    reasons: tuple[str, ...] = ()


def _day_start(now: float) -> float:
    day = dt.datetime.fromtimestamp(now, dt.timezone.utc).replace(hour=0, minute=0, second=0, microsecond=0)
    return day.timestamp()


def check_limits(engine: Engine, team: Team, phase: Phase, n_bytes: int = 0, now: float | None = None) -> None:
    """Refuse an upload of ``n_bytes`` more to ``phase`` when it is closed or the team has reached one of its
    daily limits there (UTC days).

    Raises:
        UploadError: 403, the phase is closed.
        LimitError: naming the limit, the team's use of it and when it resets.
    """
    if not phase.open:
        raise UploadError(403, f"phase {phase.name!r} is closed: it takes no more submissions (its board stays)")
    now = time.time() if now is None else now
    start = _day_start(now)
    with engine.connect() as db:
        count, used = db.execute(select(func.count(), func.coalesce(func.sum(submissions.c.n_bytes), 0)).where(and_(
            submissions.c.team_id == team.id, submissions.c.phase == phase.name, submissions.c.created_at >= start,
            submissions.c.status != "rejected"))).one()
    reset_at = start + 86_400
    reset = dt.datetime.fromtimestamp(reset_at, dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    if count >= phase.daily_submissions:
        raise LimitError(f"team {team.name!r} has made its {phase.daily_submissions} submissions of the day in phase "
                         f"{phase.name!r}; the limit resets at {reset}", reset_at)
    if used + n_bytes > phase.daily_bytes:
        raise LimitError(f"team {team.name!r} would pass its {size_text(phase.daily_bytes)} of uploads of the day in "
                         f"phase {phase.name!r} ({size_text(int(used))} used, this file {size_text(n_bytes)}); the "
                         f"limit resets at {reset}", reset_at)


PRIVATE_SOURCE = "of this challenge"  # how messages name the private ground truth (never by its path)


def load_private_ground_truth(path: Path) -> GroundTruth:
    """The challenge's ground truth, named in every message without its path (kept private)."""
    from benchmark.formats import load_ground_truth

    return dataclasses.replace(load_ground_truth(path), source=PRIVATE_SOURCE)


def checker_reasons(upload: Upload, ground_truth: Any) -> tuple[str, ...]:
    """Every problem the checker finds in the received file against the ground truth's keys (none: valid).

    The lines name the file as uploaded, never where the server keeps it.
    """
    from benchmark.formats import validate_submission
    from benchmark.leaderboard.entries import rejection_reasons

    try:
        if upload.n_bytes == 0:
            raise BenchmarkError(f"cannot read submission {upload.path}: the file is empty (0 bytes)")
        report = validate_submission(upload.path, ground_truth)
        if report.ok:
            return ()
        reasons = rejection_reasons(report.error())
    except BenchmarkError as error:
        reasons = rejection_reasons(error)
    except (ValueError, TypeError, IndexError, KeyError, OverflowError) as error:
        reasons = (f"cannot check submission {upload.path}: the checker failed on its content "
                   f"({type(error).__name__}: {error})",)
    return tuple(line.replace(str(upload.path), upload.file_name) for line in reasons)


def accept(config: ServerConfig, engine: Engine, team: Team, upload: Upload, phase: Phase,
           ground_truth: Any) -> Accepted:
    """Check the file received for ``phase`` against its ground truth and record it: stored and queued, or
    rejected with every reason (not kept).

    Raises:
        LimitError: the file would pass the team's daily bytes in the phase (nothing stored then).
    """
    try:
        check_limits(engine, team, phase, upload.n_bytes)
        reasons = checker_reasons(upload, ground_truth)
        if not reasons:
            store(upload, config.files_dir)
    finally:
        if upload.path.parent != config.files_dir / upload.sha256[:2]:
            upload.path.unlink(missing_ok=True)
    row = {"team_id": team.id, "phase": phase.name, "file_name": upload.file_name, "sha256": upload.sha256, "suffix": upload.suffix,
           "n_bytes": upload.n_bytes, "status": "rejected" if reasons else "queued", "reasons": "\n".join(reasons),
           "created_at": time.time()}
    with engine.begin() as db:
        submission_id = int(db.execute(insert(submissions).values(**row)).inserted_primary_key[0])
    return Accepted(submission_id, row["status"], upload.sha256, phase.name, reasons)


def team_submissions(engine: Engine, team_id: int) -> list[Any]:
    """The team's submissions, newest first."""
    with engine.connect() as db:
        return list(db.execute(select(submissions).where(submissions.c.team_id == team_id)
                               .order_by(submissions.c.id.desc())))


def owned_submission(engine: Engine, team_id: int, submission_id: int) -> Any | None:
    """The submission ``submission_id`` when ``team_id`` owns it, else None (another team's is not told apart
    from one that does not exist)."""
    with engine.connect() as db:
        return db.execute(select(submissions).where(and_(submissions.c.id == submission_id,
                                                         submissions.c.team_id == team_id))).first()
