"""The server's database: teams and submissions, through SQLAlchemy (SQLite in WAL mode by default).

A submission moves ``queued -> scoring -> scored | rejected``; a worker claims one with a single
conditional ``UPDATE`` (``WHERE status = 'queued'``), so two workers never score the same row. One
server uses a database at a time: :func:`server_lock` holds an exclusive lock beside a SQLite file for
the server's life, and a second server on the same file stops with a clear error before touching it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

from sqlalchemy import (
    Boolean,
    Column,
    Engine,
    Float,
    ForeignKey,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    create_engine,
    event,
    make_url,
)

from benchmark.errors import BenchmarkError
from benchmark.io import exclusive_lock

STATUSES = ("queued", "scoring", "scored", "rejected")
DATABASE_FILE = "serve.sqlite"

metadata = MetaData()

teams = Table(
    "teams", metadata,
    Column("id", Integer, primary_key=True),
    Column("name", String(200), nullable=False, unique=True),
    Column("token_salt", String(64), nullable=False),
    Column("token_hash", String(128), nullable=False),
    Column("revoked", Boolean, nullable=False, default=False),
    Column("hidden", Boolean, nullable=False, default=False),
    Column("created_at", Float, nullable=False),
)

submissions = Table(
    "submissions", metadata,
    Column("id", Integer, primary_key=True),
    Column("team_id", Integer, ForeignKey("teams.id"), nullable=False, index=True),
    Column("phase", String(40), nullable=False, index=True),  # the phase it was submitted to
    Column("file_name", String(300), nullable=False),  # as uploaded (cleaned), shown to the owner only
    Column("sha256", String(64), nullable=True, index=True),
    Column("suffix", String(8), nullable=False),
    Column("n_bytes", Integer, nullable=False),
    Column("status", String(16), nullable=False, index=True),
    Column("reasons", Text, nullable=False, default=""),  # one problem per line, when rejected
    Column("score", Float, nullable=True),  # R-AUC cNLL on the full set, once scored
    Column("worker", String(64), nullable=True),  # who is scoring it
    Column("created_at", Float, nullable=False, index=True),
    Column("scored_at", Float, nullable=True),
)

selections = Table(  # the entry a team chose to show on a phase's board instead of its best
    "selections", metadata,
    Column("team_id", Integer, ForeignKey("teams.id"), primary_key=True),
    Column("phase", String(40), primary_key=True),
    Column("submission_id", Integer, ForeignKey("submissions.id"), nullable=False),
    Column("selected_at", Float, nullable=False),
)


def sqlite_file(url: str) -> Path | None:
    """The file of a SQLite URL, None for another database (or SQLite in memory)."""
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite" or not parsed.database or parsed.database == ":memory:":
        return None
    return Path(parsed.database)


def connect(url: str) -> Engine:
    """An engine on ``url`` with the tables created; SQLite in WAL mode with a busy timeout.

    Raises:
        BenchmarkError: the database cannot be opened (named, with the driver's reason).
    """
    from sqlalchemy.exc import SQLAlchemyError

    path = sqlite_file(url)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(url, connect_args={"timeout": 30} if path is not None else {})
    if path is not None:
        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_connection, _record) -> None:  # noqa: ANN001 (the driver's connection)
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=FULL")  # a committed row survives a power cut
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.close()
    try:
        metadata.create_all(engine)
    except SQLAlchemyError as error:
        raise BenchmarkError(f"cannot open the database {make_url(url).render_as_string(hide_password=True)}: "
                             f"{error.orig if getattr(error, 'orig', None) else error}") from error
    return engine


@contextlib.contextmanager
def server_lock(url: str) -> Iterator[None]:
    """Hold ``<database>.lock`` (a SQLite file's) for the block; another server holding it is an error.

    Raises:
        BenchmarkError: another server process serves this database (its pid named).
    """
    path = sqlite_file(url)
    if path is None:
        yield
        return

    def refuse(holder: str) -> None:
        raise BenchmarkError(f"the database {path} is in use by another server ({holder}); stop that "
                             "server first, or give this one another --database")

    with exclusive_lock(path.with_name(path.name + ".lock"), on_wait=refuse):
        yield
