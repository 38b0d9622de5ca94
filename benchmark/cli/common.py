"""What every command of ``bench`` shares: the typer apps it registers on, the error console, exit codes,
the default workers and the default ground truth."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import typer
from rich.console import Console

app = typer.Typer(
    name="bench",
    help="Shifts vehicle motion prediction benchmark: score, validate, simulate, train and report.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
data_app = typer.Typer(help="Datasets: generate, inspect, render, ground truth.", no_args_is_help=True)
list_app = typer.Typer(help="List registered entries.", no_args_is_help=True)
app.add_typer(data_app, name="data")
app.add_typer(list_app, name="list")

err_console = Console(stderr=True, highlight=False)

EXIT_INVALID_INPUT = 2
EXIT_REJECTED = 3  # ranked the valid submissions; some were rejected (bench leaderboard, report, reproduce)
# threads for scoring and the bootstrap: one per core (the results do not depend on it)
DEFAULT_WORKERS = os.cpu_count() or 1


def resolve_ground_truth(path: Path | None) -> Path:
    """``path``, or when it is None the embedded default benchmark's evaluation ground truth.

    The default benchmark is simulated on first use (minutes; progress on stderr), saying so.

    Raises:
        MissingDependencyError: without ``path``, when the ``sim`` extra the simulated benchmark needs is missing.
    """
    if path is not None:
        return path
    from benchmark.optional import require

    # the simulated benchmark's code draws its maps with OpenCV; SUMO is needed on first use only
    require("sim", purpose="scoring without --ground-truth (against the embedded default benchmark)", modules=("cv2",))
    from benchmark.world.default import default_ground_truth

    err_console.print("no --ground-truth given: scoring against the embedded default benchmark's evaluation split",
                      markup=False, soft_wrap=True)
    return default_ground_truth("default", "eval")


def interrupt_on_sigterm() -> None:
    """Treat SIGTERM (``kill PID``) as Ctrl-C for the rest of this command: the command stops its
    worker processes and exits with 130 instead of dying at once and leaving them running."""

    def stop(signum, frame):  # noqa: ANN001 (signal handler signature)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
