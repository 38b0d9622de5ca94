"""``bench serve CHALLENGE_DIR`` (the challenge server) and ``bench serve admin ...`` (its teams)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import click
import typer
from typer.core import TyperGroup

from benchmark.cli.common import app
from benchmark.cli.render import stdout_console

if TYPE_CHECKING:
    from benchmark.serve.config import Phase


class _ServeGroup(TyperGroup):
    """``bench serve DIR ...`` runs the server (the hidden ``start`` command); ``bench serve admin`` is a group."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and args[0] not in ("--help", "-h"):
            args = ["start", *args]
        return super().parse_args(ctx, args)


serve_app = typer.Typer(cls=_ServeGroup, no_args_is_help=True,
                        help="A challenge server: bench serve CHALLENGE_DIR --ground-truth GT; teams with "
                        "bench serve admin.")
admin_app = typer.Typer(help="Add, list, revoke and hide teams; rescore submissions.", no_args_is_help=True)
serve_app.add_typer(admin_app, name="admin")
app.add_typer(serve_app, name="serve")

ChallengeDir = Annotated[Path, typer.Argument(help="The challenge folder (bench challenge prepare --out); the "
                                              "server keeps its state in <DIR>/server/.")]
Database = Annotated[str | None, typer.Option(help="A SQLAlchemy database URL; default: SQLite in "
                                             "<DIR>/server/serve.sqlite.", show_default=False)]


def _engine(challenge_dir: Path, database: str | None):  # noqa: ANN202 (sqlalchemy is imported lazily)
    from benchmark.optional import require
    from benchmark.serve.config import ServerConfig
    from benchmark.serve.db import connect

    require("serve", purpose="bench serve")
    if not challenge_dir.is_dir():
        from benchmark.errors import BenchmarkError

        raise BenchmarkError(f"challenge folder {challenge_dir} does not exist (bench challenge prepare --out)")
    return connect(ServerConfig(challenge_dir, database=database).database_url())


@serve_app.command("start")
def serve_command(
    challenge_dir: ChallengeDir,
    ground_truth: Annotated[Path | None, typer.Option("--ground-truth", "-g", help="The private ground truth "
                                                      "(bench challenge prepare --ground-truth) of a challenge of "
                                                      "one phase; without it, the phases of <DIR>/phases.toml.",
                                                      show_default=False)] = None,
    phases: Annotated[Path | None, typer.Option(help="A phases file instead of <DIR>/phases.toml: [[phase]] "
                                                "tables of name, ground_truth, daily_submissions, daily_mb, open.",
                                                show_default=False)] = None,
    host: Annotated[str, typer.Option(help="Address to listen on (put a TLS reverse proxy in front).")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port to listen on.")] = 8000,
    database: Database = None,
    workers: Annotated[int, typer.Option(help="Scoring processes.")] = 2,
    daily_submissions: Annotated[int | None, typer.Option(help="Accepted submissions per team per UTC day (with "
                                                          "--ground-truth; default 5).", show_default=False)] = None,
    daily_mb: Annotated[float | None, typer.Option(help="Megabytes of accepted uploads per team per UTC day (with "
                                                   "--ground-truth; default 10737).", show_default=False)] = None,
    max_upload_mb: Annotated[float, typer.Option(help="The largest upload accepted, in megabytes.")] = 2048,
    n_resamples: Annotated[int, typer.Option(help="Scene-bootstrap resamples (as bench leaderboard's).")] = 1000,
    seed: Annotated[int, typer.Option(help="Seed of all resampling (as bench leaderboard's).")] = 0,
) -> None:
    """Serve the challenge: the current phase's board at /, each phase's at /phases/NAME, uploads at /submit
    and POST /api/submissions, scored by worker processes with bench leaderboard's code and score cache.
    One server per database."""
    from benchmark.leaderboard import LeaderboardConfig
    from benchmark.optional import require
    from benchmark.serve.config import ServerConfig
    from benchmark.serve.run import serve

    require("serve", purpose="bench serve")
    config = ServerConfig(challenge_dir, _phases(challenge_dir, ground_truth, phases, daily_submissions, daily_mb),
                          database, workers=workers, max_upload_bytes=int(max_upload_mb * 1e6),
                          leaderboard=LeaderboardConfig(n_resamples=n_resamples, seed=seed))
    serve(config, host, port)


def _phases(challenge_dir: Path, ground_truth: Path | None, phases_file: Path | None, daily_submissions: int | None,
            daily_mb: float | None) -> tuple[Phase, ...]:
    """One phase of ``--ground-truth`` and the daily options, or the phases of the phases file."""
    from benchmark.errors import BenchmarkError
    from benchmark.serve.config import DEFAULT_DAILY_BYTES, DEFAULT_DAILY_SUBMISSIONS, PHASES_FILE, Phase, load_phases

    default = challenge_dir / PHASES_FILE
    if ground_truth is not None:
        if phases_file is not None or default.is_file():
            raise BenchmarkError(f"give either --ground-truth or a phases file ({phases_file or default}), not both")
        return (Phase("main", ground_truth,
                      DEFAULT_DAILY_SUBMISSIONS if daily_submissions is None else daily_submissions,
                      DEFAULT_DAILY_BYTES if daily_mb is None else int(daily_mb * 1e6)),)
    if daily_submissions is not None or daily_mb is not None:
        raise BenchmarkError("--daily-submissions and --daily-mb go with --ground-truth; a phases file sets each "
                             "phase's limits (daily_submissions, daily_mb)")
    if phases_file is None and not default.is_file():
        raise BenchmarkError(f"no ground truth: give --ground-truth GT, or write the phases in {default}")
    return load_phases(phases_file or default)


@admin_app.command("add-team")
def add_team_command(challenge_dir: ChallengeDir, name: Annotated[str, typer.Argument(help="The team's name.")],
                     database: Database = None) -> None:
    """Add a team and print its token, once: only a salted hash of it is kept."""
    from benchmark.serve.teams import add_team

    team, token = add_team(_engine(challenge_dir, database), name)
    stdout_console().print(f"team {team.name!r} (id {team.id}); its token, shown only now:\n{token}", markup=False,
                           soft_wrap=True)


@admin_app.command("list-teams")
def list_teams_command(challenge_dir: ChallengeDir, database: Database = None) -> None:
    """List the teams: id, name, submissions, revoked, hidden."""
    from benchmark.serve.teams import list_teams

    console = stdout_console()
    for t in list_teams(_engine(challenge_dir, database)):
        flags = ", ".join(f for f, on in (("revoked", t.revoked), ("hidden", t.hidden)) if on)
        console.print(f"{t.id}\t{t.name}\t{t.n_submissions} submissions" + (f"\t{flags}" if flags else ""),
                      markup=False, soft_wrap=True)


def _flag(challenge_dir: Path, name: str, database: str | None, flag: str, value: bool) -> None:
    from benchmark.serve.teams import set_flag

    team = set_flag(_engine(challenge_dir, database), name, flag, value)
    stdout_console().print(f"team {team.name!r}: {flag if value else 'not ' + flag}", markup=False, soft_wrap=True)


@admin_app.command("revoke")
def revoke_command(challenge_dir: ChallengeDir, name: Annotated[str, typer.Argument(help="The team's name.")],
                   database: Database = None) -> None:
    """Revoke a team's token (its uploads are refused with 403; its entries stay on the board)."""
    _flag(challenge_dir, name, database, "revoked", True)


@admin_app.command("hide")
def hide_command(challenge_dir: ChallengeDir, name: Annotated[str, typer.Argument(help="The team's name.")],
                 database: Database = None,
                 show: Annotated[bool, typer.Option("--show", help="Show the team again.")] = False) -> None:
    """Take a team's entries off the public board (--show puts them back)."""
    _flag(challenge_dir, name, database, "hidden", not show)


@admin_app.command("rescore")
def rescore_command(challenge_dir: ChallengeDir,
                    submission: Annotated[int | None, typer.Option(help="Only this submission id.",
                                                                   show_default=False)] = None,
                    database: Database = None) -> None:
    """Queue scored submissions again (all, or one); a running server's workers score them."""
    from benchmark.serve.config import ServerConfig
    from benchmark.serve.queue import rescore

    n = rescore(ServerConfig(challenge_dir, database=database), _engine(challenge_dir, database), submission)
    stdout_console().print(f"{n} submission(s) queued for scoring", markup=False, soft_wrap=True)
