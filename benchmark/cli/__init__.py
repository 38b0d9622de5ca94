"""The ``bench`` command line: each command parses, calls one library function and renders.

Commands live in one module per room (scoring, data, baselines, leaderboard); this module builds the
app and turns the library's :class:`~benchmark.errors.BenchmarkError` into a message and exit code 2.
A command that needs an optional module which is not installed says which extra to install (exit 2).

Exit codes: 0 success; 2 invalid input or options, or a missing optional dependency; 3 a leaderboard or
report that ranked the valid submissions and rejected others (listed in its output); 130 interrupted.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import typer
from rich.console import Console

from benchmark.errors import BenchmarkError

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
    from benchmark.report.optional import require

    # the simulated benchmark's code draws its maps with OpenCV; SUMO is needed on first use only
    require("sim", purpose="scoring without --ground-truth (against the embedded default benchmark)", modules=("cv2",))
    from benchmark.world.default import default_ground_truth

    err_console.print("no --ground-truth given: scoring against the embedded default benchmark's evaluation split",
                      markup=False, soft_wrap=True)
    return default_ground_truth("default", "eval")


def _register_commands() -> None:
    # imported for their side effect of adding commands; none imports torch or SUMO at module level
    from benchmark.cli import baselines, challenge, data, leaderboard, pipeline, scoring, world  # noqa: F401


def main() -> None:
    """Entry point of the ``bench`` console script."""
    from benchmark.report.optional import missing_module_error

    _register_commands()
    try:
        app()
    except BenchmarkError as error:
        err_console.print(f"error: {error}", markup=False, soft_wrap=True)
        sys.exit(EXIT_INVALID_INPUT)
    except ImportError as error:  # an optional module imported deep inside a command
        advice = missing_module_error(error, "this command")
        if advice is None:
            raise
        err_console.print(f"error: {advice}", markup=False, soft_wrap=True)
        sys.exit(EXIT_INVALID_INPUT)
    except KeyboardInterrupt:
        err_console.print("interrupted", markup=False)
        sys.exit(130)
