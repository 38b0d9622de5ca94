"""``bench reproduce``: the whole pipeline on the embedded benchmark in one command."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from benchmark.cli.common import Output, app, check_outputs, resumable
from benchmark.cli.leaderboard import print_rejected
from benchmark.cli.render import print_whole, stdout_console


SUBMISSIONS_DIR = Path("runs/reproduce/submissions")
REPORT_DIR = Path("reports/default")
RUNS_DIR = Path("runs")


@app.command("reproduce")
def reproduce_command(
    preset: Annotated[str, typer.Option("--preset", help="Simulated benchmark preset: tiny, small or default.")] = "default",
    submissions_dir: Annotated[
        Path, typer.Option("--submissions-dir", help="Where the baselines' eval submissions are written.")
    ] = SUBMISSIONS_DIR,
    out: Annotated[Path, typer.Option("--out", help="Report folder (index.html and the tables).")] = REPORT_DIR,
    runs_dir: Annotated[Path, typer.Option("--runs-dir", help="Training runs and checkpoints (reused when they match).")] = RUNS_DIR,
    device: Annotated[str, typer.Option("--device", help="cpu or cuda.")] = "cpu",
    epochs: Annotated[
        int | None, typer.Option("--epochs", help="Training epochs of the learned baselines (default: their presets').")
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of every baseline run and of the resampling.")] = 0,
    ladder: Annotated[bool, typer.Option("--ladder", help="Also score every baseline on the shift-severity ladder.")] = False,
    wide: Annotated[bool, typer.Option("--wide", help="Print every column of the ranked tables, one line per entry.")] = False,
) -> None:
    """Simulate the benchmark (first use), run every baseline on it, rank them and write the HTML report.

    Needs the torch, sim and report extras (the all extra of shifts-bench). Exits with 3 when a
    baseline's submission was rejected (listed after the tables), as bench leaderboard does.
    """
    if device not in ("cpu", "cuda"):
        raise typer.BadParameter(f"--device must be cpu or cuda; got {device!r}")
    from benchmark.optional import require

    require("torch", "sim", "report", purpose="bench reproduce (training, simulation and the report)")
    from baselines.reproduce import reproduce

    submissions_dir, out, runs_dir = check_outputs(
        Output(submissions_dir, "--submissions-dir", folder=True, default=SUBMISSIONS_DIR),
        Output(out, "--out", folder=True, default=REPORT_DIR),
        Output(runs_dir, "--runs-dir", folder=True, default=RUNS_DIR))

    console = stdout_console()

    def announce(entry, result) -> None:  # noqa: ANN001 (typed in baselines.reproduce)
        figures = result.eval_metrics if result is not None else {}
        shown = ", ".join(f"{k} {v:.3f}" for k, v in figures.items() if k in ("r_auc_cnll_all", "cnll_all", "min_ade_all"))
        console.print(f"{entry.baseline}: wrote {result.submission_path} {shown}", markup=False)

    with resumable("run the same command again to resume (finished steps are reused)"):
        result = reproduce(preset=preset, submissions_dir=submissions_dir, report_dir=out, runs_dir=runs_dir,
                           device=device, epochs=epochs, seed=seed, on_entry=announce, ladder=ladder)
    from benchmark.report.terminal import rich_tables

    print_whole(console, rich_tables(result.board, wide=wide))
    console.print(f"wrote {result.report['html']}", markup=False, soft_wrap=True)
    print_rejected(console, result.board)
