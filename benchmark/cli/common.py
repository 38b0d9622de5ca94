"""What every command of ``bench`` shares: the typer apps it registers on, the error console, exit codes,
the default workers, the default ground truth, the check of output paths and how an interrupt ends."""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer
from rich.console import Console

from benchmark.errors import BenchmarkError

# rich_markup_mode=None: the plain help of click, which wraps at any width without cutting an option's
# name or default and shows no value for a flag (rich's panels print "<bool>" beside --wide); as wide as
# the terminal (COLUMNS, else 80), not at most 80 columns
app = typer.Typer(
    name="bench",
    help="Shifts vehicle motion prediction benchmark: score, validate, simulate, train and report.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,
    context_settings={"max_content_width": 1 << 16},
)
data_app = typer.Typer(help="Datasets: generate, inspect, render, ground truth.", no_args_is_help=True,
                       rich_markup_mode=None)
list_app = typer.Typer(help="List registered entries.", no_args_is_help=True, rich_markup_mode=None)
app.add_typer(data_app, name="data")
app.add_typer(list_app, name="list")

err_console = Console(stderr=True, highlight=False)

EXIT_INVALID_INPUT = 2
EXIT_REJECTED = 3  # ranked the valid submissions; some were rejected (bench leaderboard, report, reproduce)
EXIT_INTERRUPTED = 130  # Ctrl-C (SIGINT): 128 + 2, as a shell reports it
EXIT_TERMINATED = 143  # SIGTERM (kill PID): 128 + 15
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


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C raises KeyboardInterrupt, so that a command stops the same way."""


@contextlib.contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """Within the block, SIGTERM (``kill PID``) raises :class:`Terminated` in the main thread instead of
    ending the process at once: the command stops its worker processes and exits with 143, leaving
    nothing running. The previous handler is restored after the block."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):  # noqa: ANN001 (signal handler signature)
        raise Terminated

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def interrupted(error: KeyboardInterrupt, hint: str = "") -> typer.Exit:
    """Print "interrupted" (with ``hint``, e.g. how to resume) as one line; the exit to raise: 143 after
    SIGTERM, 130 after Ctrl-C."""
    err_console.print("interrupted" + (f"; {hint}" if hint else ""), markup=False, soft_wrap=True)
    return typer.Exit(EXIT_TERMINATED if isinstance(error, Terminated) else EXIT_INTERRUPTED)


@contextlib.contextmanager
def resumable(hint: str = "run the same command again to resume") -> Iterator[None]:
    """An interrupt in the block ends the command with one line saying how to resume (exit 130/143)."""
    try:
        yield
    except KeyboardInterrupt as error:
        raise interrupted(error, hint) from None


@dataclass(frozen=True)
class Output:
    """One file or folder a command writes, as given on its command line.

    Attributes:
        path: the path given (None: the option was not given; nothing to check).
        option: the option or argument that gave it, named when two outputs are the same path.
        suffixes: the suffixes a file may have, compared in lower case (any when empty).
        folder: a folder rather than a file.
        default: the option's default; its missing parent folders are made, those of a path given are not.
    """

    path: Path | None
    option: str
    suffixes: tuple[str, ...] = ()
    folder: bool = False
    default: Path | None = None


def check_outputs(*outputs: Output) -> list[Path | None]:
    """The absolute paths of a command's outputs, checked before it starts (the output-path rule of
    :func:`benchmark.io.check_output_file` and :func:`~benchmark.io.check_output_folder`), in order.

    Raises:
        BenchmarkError: every problem of every output, one line each, and two outputs that are one path.
    """
    from benchmark.io import check_output_file, check_output_folder

    paths: list[Path | None] = []
    problems: list[str] = []
    for out in outputs:
        if out.path is None:
            paths.append(None)
            continue
        parents = out.default is not None and Path(out.path) == Path(out.default)
        try:
            paths.append(check_output_folder(out.path, make_parents=parents) if out.folder else
                         check_output_file(out.path, out.suffixes, make_parents=parents))
        except BenchmarkError as error:
            problems.append(str(error))
            paths.append(None)
    given = [(out, path) for out, path in zip(outputs, paths) if path is not None]
    for i, (out, path) in enumerate(given):
        for other, other_path in given[:i]:
            if path == other_path:
                problems.append(f"output {out.path}: given to both {other.option} and {out.option}; each needs "
                                "its own path")
    if problems:
        raise BenchmarkError("\n".join(problems))
    return paths


def renamed(value: Any, old_value: Any) -> Any:
    """The value of an option given by its name, or by its old name (kept, hidden from the help, for a
    release): ``old_value`` when that was given (it is None otherwise)."""
    return value if old_value is None else old_value
