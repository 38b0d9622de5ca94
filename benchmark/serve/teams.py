"""Teams and their tokens: a token is shown once, when its team is added; only a salted hash is stored.

A token reads ``<team id>.<secret>``: the id finds the row, and the secret is checked against that row's
salted PBKDF2-SHA256 hash in constant time. The secret is 32 random bytes, so the hash needs no
many-round stretching to resist guessing; the rounds below only make a stolen database slow to test.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import time
from dataclasses import dataclass

from sqlalchemy import Engine, func, insert, select, update

from benchmark.errors import BenchmarkError
from benchmark.serve.db import submissions, teams
from benchmark.text import clean_text

HASH_ROUNDS = 20_000
MAX_NAME_CHARS = 200


@dataclass(frozen=True)
class Team:
    """A team as stored (never its token)."""

    id: int
    name: str
    revoked: bool
    hidden: bool
    n_submissions: int = 0


def _hash(secret: str, salt: str) -> str:
    return hashlib.pbkdf2_hmac("sha256", secret.encode("utf-8"), bytes.fromhex(salt), HASH_ROUNDS).hex()


def add_team(engine: Engine, name: str) -> tuple[Team, str]:
    """Add a team; returns it and its token (the only time the token exists in clear).

    Raises:
        BenchmarkError: an empty or over-long name, or one another team has.
    """
    name = clean_text(name.strip(), MAX_NAME_CHARS + 1)
    if not name or len(name) > MAX_NAME_CHARS:
        raise BenchmarkError(f"a team name must have 1 to {MAX_NAME_CHARS} characters; got {len(name)}")
    secret, salt = secrets.token_urlsafe(32), secrets.token_hex(16)
    with engine.begin() as db:
        if db.execute(select(teams.c.id).where(teams.c.name == name)).first() is not None:
            raise BenchmarkError(f"a team called {name!r} already exists (bench serve admin list-teams)")
        row = db.execute(insert(teams).values(name=name, token_salt=salt, token_hash=_hash(secret, salt),
                                              revoked=False, hidden=False, created_at=time.time()))
        team_id = int(row.inserted_primary_key[0])
    return Team(team_id, name, False, False), f"{team_id}.{secret}"


def list_teams(engine: Engine) -> list[Team]:
    """Every team, in the order added, with its number of submissions."""
    counts = (select(submissions.c.team_id, func.count().label("n")).group_by(submissions.c.team_id).subquery())
    query = (select(teams.c.id, teams.c.name, teams.c.revoked, teams.c.hidden, func.coalesce(counts.c.n, 0))
             .outerjoin(counts, counts.c.team_id == teams.c.id).order_by(teams.c.id))
    with engine.connect() as db:
        return [Team(int(i), n, bool(r), bool(h), int(c)) for i, n, r, h, c in db.execute(query)]


def find_team(engine: Engine, name: str) -> Team:
    """The team called ``name``.

    Raises:
        BenchmarkError: no such team (the names listed).
    """
    for team in list_teams(engine):
        if team.name == name:
            return team
    names = ", ".join(repr(t.name) for t in list_teams(engine)) or "none"
    raise BenchmarkError(f"no team called {name!r}; teams: {names}")


def set_flag(engine: Engine, name: str, flag: str, value: bool = True) -> Team:
    """Set ``revoked`` (its token stops working) or ``hidden`` (its entries leave the public board)."""
    if flag not in ("revoked", "hidden"):
        raise BenchmarkError(f"unknown team flag {flag!r}; expected 'revoked' or 'hidden'")
    team = find_team(engine, name)
    with engine.begin() as db:
        db.execute(update(teams).where(teams.c.id == team.id).values({flag: value}))
    return find_team(engine, name)


def authenticate(engine: Engine, token: str | None) -> tuple[Team | None, str]:
    """The team of ``token``, or None with why not (``"missing"``, ``"invalid"`` or ``"revoked"``)."""
    if not token:
        return None, "missing"
    team_id, _, secret = token.strip().partition(".")
    if not team_id.isdigit() or not secret or len(token) > 200:
        return None, "invalid"
    with engine.connect() as db:
        row = db.execute(select(teams).where(teams.c.id == int(team_id))).first()
    if row is None or not hmac.compare_digest(_hash(secret, row.token_salt), row.token_hash):
        return None, "invalid"
    if row.revoked:
        return None, "revoked"
    return Team(row.id, row.name, bool(row.revoked), bool(row.hidden)), ""
