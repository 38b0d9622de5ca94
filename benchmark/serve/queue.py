"""The scoring queue: workers claim queued submissions and score them with ``bench leaderboard``'s code.

A worker is a process of its own (never the web server's request handler), holding every phase's ground
truth. It claims the oldest queued submission with one conditional ``UPDATE`` (only a row still
``queued`` moves to ``scoring``, named after the worker), scores the stored file against its phase's
ground truth with :func:`benchmark.leaderboard.score_submission` through the shared score cache (so a
file submitted twice is scored once, and ``bench leaderboard`` on the same files reads the same
entries), and records ``scored`` with its R-AUC cNLL or ``rejected`` with every reason, again only while
the row is still its own. A server that starts requeues whatever was being scored when it stopped; one
whose worker dies requeues that worker's row and starts another.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from pathlib import Path

from sqlalchemy import Engine, and_, func, select, update

from benchmark.errors import BenchmarkError
from benchmark.serve.config import ServerConfig
from benchmark.serve.db import submissions

log = logging.getLogger(__name__)


def worker_name() -> str:
    """This process's name in the ``worker`` column: ``host:pid``."""
    return f"{socket.gethostname()}:{os.getpid()}"


def claim(engine: Engine, worker: str) -> tuple[int, Path, str, str] | None:
    """Move the oldest queued submission to ``scoring`` for ``worker``: (id, stored file, sha256, phase), or
    None."""
    oldest = select(func.min(submissions.c.id)).where(submissions.c.status == "queued").scalar_subquery()
    with engine.begin() as db:
        moved = db.execute(update(submissions).where(and_(submissions.c.id == oldest,
                                                          submissions.c.status == "queued"))
                           .values(status="scoring", worker=worker)).rowcount
        if not moved:
            return None
        row = db.execute(select(submissions.c.id, submissions.c.sha256, submissions.c.suffix, submissions.c.phase)
                         .where(and_(submissions.c.status == "scoring", submissions.c.worker == worker))
                         .order_by(submissions.c.id.desc())).first()
    return int(row.id), Path(row.sha256[:2]) / f"{row.sha256}{row.suffix}", row.sha256, row.phase


def finish(engine: Engine, submission_id: int, worker: str, score: float | None, reasons: tuple[str, ...]) -> bool:
    """Record a claimed row's outcome (``scored`` with ``score``, or ``rejected``), if it is still ``worker``'s."""
    values = ({"status": "scored", "score": score} if not reasons
              else {"status": "rejected", "reasons": "\n".join(reasons)})
    with engine.begin() as db:
        done = db.execute(update(submissions).where(and_(
            submissions.c.id == submission_id, submissions.c.status == "scoring", submissions.c.worker == worker))
            .values(**values, scored_at=time.time())).rowcount
    return bool(done)


def requeue(engine: Engine, worker: str | None = None) -> int:
    """Put back in the queue what ``worker`` (None: any worker) was scoring; returns how many rows."""
    where = submissions.c.status == "scoring"
    if worker is not None:
        where = and_(where, submissions.c.worker == worker)
    with engine.begin() as db:
        return db.execute(update(submissions).where(where).values(status="queued", worker=None)).rowcount


def score_stored(config: ServerConfig, relative: Path, sha256: str, ground_truth, gt_sha256: str,  # noqa: ANN001
                 cache) -> tuple[float | None, tuple[str, ...]]:  # noqa: ANN001 (loaded lazily)
    """Score one stored file as ``bench leaderboard`` does: (its R-AUC cNLL on the full set, no reasons), or
    (None, the reasons it cannot be scored, naming the file ``submission<suffix>``)."""
    from benchmark.leaderboard import score_submission
    from benchmark.leaderboard.cells import cell
    from benchmark.leaderboard.columns import COLUMNS_BY_KEY, RANK_COLUMN
    from benchmark.leaderboard.entries import rejection_reasons

    path = config.files_dir / relative
    try:
        scored = score_submission(path, sha256, ground_truth, gt_sha256, config.leaderboard, cache)
    except BenchmarkError as error:
        return None, tuple(line.replace(str(path), f"submission{relative.suffix}")
                           for line in rejection_reasons(error))
    return cell(scored.result.subsets["full"], COLUMNS_BY_KEY[RANK_COLUMN]).value, ()


def work(config: ServerConfig, parent_pid: int) -> None:
    """A worker process's loop: claim, score, record, until the server that started it is gone."""
    from benchmark.io import file_sha256
    from benchmark.leaderboard.cache import ScoreCache
    from benchmark.serve.db import connect
    from benchmark.serve.intake import load_private_ground_truth

    logging.basicConfig(level=logging.INFO, format="%(asctime)s worker %(process)d %(levelname)s %(message)s")
    engine = connect(config.database_url())
    truths = {p.name: (load_private_ground_truth(p.ground_truth), file_sha256(p.ground_truth)) for p in config.phases}
    cache, me = ScoreCache(config.cache_dir), worker_name()
    while os.getppid() == parent_pid:
        job = claim(engine, me)
        if job is None:
            time.sleep(config.poll_s)
            continue
        submission_id, relative, sha, phase = job
        started = time.perf_counter()
        if phase in truths:
            score, reasons = score_stored(config, relative, sha, *truths[phase], cache)
        else:  # a phase taken out of phases.toml since it was submitted
            score, reasons = None, (f"phase {phase!r} is not served any more; nothing was scored",)
        recorded = finish(engine, submission_id, me, score, reasons)
        log.info("submission %d %s in %.1f s%s", submission_id, "scored" if not reasons else "rejected",
                 time.perf_counter() - started, "" if recorded else " (requeued meanwhile: not recorded)")


def rescore(config: ServerConfig, engine: Engine, submission_id: int | None = None) -> int:
    """Queue scored (and worker-rejected) submissions again, all or one; returns how many.

    Their files are scored again by the workers: a cache hit unless the scoring code, the ground truth or
    the settings changed.
    """
    query = select(submissions.c.id, submissions.c.sha256, submissions.c.suffix).where(
        submissions.c.status.in_(("scored", "rejected")))
    if submission_id is not None:
        query = query.where(submissions.c.id == submission_id)
    with engine.begin() as db:
        ids = [row.id for row in db.execute(query)
               if row.sha256 and (config.files_dir / row.sha256[:2] / f"{row.sha256}{row.suffix}").is_file()]
        if ids:
            db.execute(update(submissions).where(submissions.c.id.in_(ids))
                       .values(status="queued", worker=None, score=None, reasons=""))
    return len(ids)
