"""``bench leaderboard`` and ``bench report``.

A submission that cannot be scored is rejected, not fatal: the others are ranked, the rejected ones are
listed with their reasons on stdout and in every written file, a warning goes to stderr and the
command exits with 3 (:data:`~benchmark.cli.EXIT_REJECTED`) after writing its files. ``--strict``
makes any rejection an error (exit 2, nothing written).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from benchmark.cli.common import EXIT_REJECTED, Output, app, check_outputs, err_console, renamed, resolve_ground_truth
from benchmark.cli.render import print_whole, stdout_console
from benchmark.errors import BenchmarkError

EXIT_STATUS_HELP = (
    "Exit status: 0 when every submission was ranked; 3 when the valid ones were ranked and others rejected "
    "(each listed with its reasons, on stdout and in every written file); 2 on invalid input or options, when no "
    "submission could be scored, or with --strict when any was rejected (then nothing is written)."
)


LEADERBOARD_DIR = Path("reports/leaderboard")
REPORT_DIR = Path("reports/latest")


def _console() -> Console:
    return stdout_console()  # made per command: it reads the terminal width then


Submissions = Annotated[list[Path] | None, typer.Argument(
    help="Submission files (.npz, .pb) or folders of them; default: submissions/.", show_default=False)]
GroundTruthOption = Annotated[
    Path | None,
    typer.Option("--ground-truth", "-g", help="The ground-truth file to score against; default: the embedded benchmark's eval split."),
]
Resamples = Annotated[int, typer.Option("--resamples", min=1,
                                        help="Scene-bootstrap resamples of every interval and paired test.")]
OldResamples = Annotated[int | None, typer.Option("--n-resamples", min=1, hidden=True)]  # the old name, kept hidden
Seed = Annotated[int, typer.Option(help="Seed of all resampling.")]
MinTagCount = Annotated[int, typer.Option(help="Hide per-tag cells with fewer requests than this.")]
CacheDir = Annotated[Path, typer.Option(help="Where scored submissions are cached.")]
CACHE_DIR = Path(".bench-cache")
NoCache = Annotated[bool, typer.Option("--no-cache", help="Score every submission again; write no cache.")]
Strict = Annotated[bool, typer.Option("--strict", help="Rank nothing and exit 2 when any submission is rejected, "
                                      "listing every rejected one.")]
Wide = Annotated[bool, typer.Option("--wide", help="Print every column (gap to the leader, significance, all "
                                    "metrics), one line per entry; the written files always have them all.")]
LadderRoot = Annotated[Path | None, typer.Option(
    "--ladder", help="A dataset root with a shift-severity ladder (<root>/ladder/ladder.json): adds its section "
    "to the page and writes ladder.json and ladder.csv; needs --ladder-submissions.", show_default=False)]
LadderSubmissions = Annotated[Path | None, typer.Option(
    "--ladder-submissions", help="Folder of the ladder submissions: <DIR>/<level folder>/<entry>.npz, one file per "
    "level for every entry.", show_default=False)]


def _folders(out: Path, default_out: Path, cache_dir: Path, no_cache: bool) -> list[Path | None]:
    """The checked output folder and cache folder (None with --no-cache): :func:`check_outputs`."""
    return check_outputs(Output(out, "--out", folder=True, default=default_out),
                         Output(None if no_cache else cache_dir, "--cache-dir", folder=True, default=CACHE_DIR))


def _board(submissions: list[Path] | None, ground_truth: Path | None, n_resamples: int, seed: int, min_tag_count: int,
           cache_dir: Path | None, strict: bool):  # noqa: ANN202  (the Leaderboard type is imported lazily)
    from benchmark.leaderboard import LeaderboardConfig, leaderboard

    config = LeaderboardConfig(n_resamples=n_resamples, seed=seed, min_tag_count=min_tag_count)
    return leaderboard(submissions or (), ground_truth=resolve_ground_truth(ground_truth), config=config,
                       cache_dir=cache_dir, strict=strict)


def print_rejected(console: Console, board: Any) -> None:
    """List the rejected submissions on ``console`` (one line per reason) and exit with EXIT_REJECTED, if any."""
    from benchmark.report.terminal import rejected_lines

    lines = rejected_lines(board)
    if not lines:
        return
    for line in lines:
        console.print(line, markup=False, soft_wrap=True)
    total = len(board.rejected) + len(board.entries)
    err_console.print(f"warning: {len(board.rejected)} of {total} submissions rejected and not ranked (listed on "
                      f"stdout and in the written files); exit status {EXIT_REJECTED}", markup=False, soft_wrap=True)
    raise typer.Exit(EXIT_REJECTED)


@app.command("leaderboard", epilog=EXIT_STATUS_HELP)
def leaderboard_command(
    submissions: Submissions = None,
    ground_truth: GroundTruthOption = None,
    out: Annotated[Path, typer.Option(help="Folder for leaderboard.csv/.json/.md.")] = LEADERBOARD_DIR,
    resamples: Resamples = 1000,
    seed: Seed = 0,
    min_tag_count: MinTagCount = 30,
    cache_dir: CacheDir = CACHE_DIR,
    no_cache: NoCache = False,
    strict: Strict = False,
    wide: Wide = False,
    n_resamples: OldResamples = None,
) -> None:
    """Score and rank submissions by R-AUC of cNLL; print the tables and write CSV, JSON and Markdown.

    The tables printed are compact (rank, entry, R-AUC cNLL, cNLL, minADE, minFDE, each value over its 95%
    interval); --wide prints every column. Submissions that cannot be scored are listed, not ranked.
    """
    from benchmark.report.terminal import rich_tables
    from benchmark.report.writers import write_tables

    out, cache_dir = _folders(out, LEADERBOARD_DIR, cache_dir, no_cache)
    board = _board(submissions, ground_truth, renamed(resamples, n_resamples), seed, min_tag_count, cache_dir, strict)
    paths = write_tables(board, out)  # before printing: the files are written even when stdout closes early
    console = _console()
    print_whole(console, rich_tables(board, wide=wide))
    console.print(f"wrote {', '.join(str(p) for p in paths.values())}", markup=False, soft_wrap=True)
    print_rejected(console, board)


def _ladder(root: Path | None, submissions: Path | None, n_resamples: int, seed: int,  # noqa: ANN202
            cache_dir: Path | None):
    """The scored shift-severity ladder, or None without ``--ladder``."""
    if root is None and submissions is None:
        return None
    if root is None or submissions is None:
        given = "--ladder" if submissions is None else "--ladder-submissions"
        missing = "--ladder-submissions" if submissions is None else "--ladder"
        raise BenchmarkError(f"{given} needs {missing} too: the ladder's dataset root and its submissions folder")
    from benchmark.leaderboard import LeaderboardConfig
    from benchmark.leaderboard.ladder import score_ladder
    from benchmark.world.ladder import read_ladder

    config = LeaderboardConfig(n_resamples=n_resamples, seed=seed)
    return score_ladder(read_ladder(root), submissions, config=config, cache_dir=cache_dir)


@app.command("report", epilog=EXIT_STATUS_HELP)
def report_command(
    submissions: Submissions = None,
    ground_truth: GroundTruthOption = None,
    out: Annotated[Path, typer.Option(help="Report folder (index.html and the tables).")] = REPORT_DIR,
    title: Annotated[str, typer.Option(help="Page title.")] = "Shifts motion prediction leaderboard",
    resamples: Resamples = 1000,
    seed: Seed = 0,
    min_tag_count: MinTagCount = 30,
    cache_dir: CacheDir = CACHE_DIR,
    no_cache: NoCache = False,
    ladder: LadderRoot = None,
    ladder_submissions: LadderSubmissions = None,
    strict: Strict = False,
    n_resamples: OldResamples = None,
) -> None:
    """Write the self-contained HTML report (and the tables) for the ranked submissions; print the compact tables.

    With --ladder, every entry of --ladder-submissions is also scored on each shift-severity level, first:
    a bad ladder stops the command before the leaderboard is scored and before any file is written.
    Submissions that cannot be scored are listed on the page, not ranked. The page's figures need
    matplotlib, in the report extra of shifts-bench.
    """
    from benchmark.optional import require
    from benchmark.report.terminal import rich_tables
    from benchmark.report.writers import write_report

    require("report", purpose="bench report (the page's figures)", modules=("matplotlib",))  # before any scoring
    out, cache_dir = _folders(out, REPORT_DIR, cache_dir, no_cache)
    resamples = renamed(resamples, n_resamples)
    scored_ladder = _ladder(ladder, ladder_submissions, resamples, seed, cache_dir)
    board = _board(submissions, ground_truth, resamples, seed, min_tag_count, cache_dir, strict)
    paths = write_report(board, out, title=title, ladder=scored_ladder)
    extra = "" if scored_ladder is None else f"; ladder {paths['ladder_json']}"
    rejected = f", {len(board.rejected)} rejected" if board.rejected else ""
    console = _console()
    print_whole(console, rich_tables(board))
    console.print(f"wrote {paths['html']} ({len(board.entries)} entries{rejected}){extra}", markup=False,
                  soft_wrap=True)
    print_rejected(console, board)
