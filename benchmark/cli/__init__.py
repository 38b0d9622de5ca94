"""The ``bench`` command line: each command parses, calls one library function and renders.

Commands live in one module per room (scoring, data, baselines, leaderboard), each registering on the
app of :mod:`benchmark.cli.common`; this module registers them all and turns the library's
:class:`~benchmark.errors.BenchmarkError` into a message and exit code 2.
A command that needs an optional module which is not installed says which extra to install (exit 2).

Exit codes: 0 success; 2 invalid input or options, or a missing optional dependency; 3 a leaderboard or
report that ranked the valid submissions and rejected others (listed in its output); 130 interrupted.
"""

from __future__ import annotations

import inspect
import sys

import typer

from benchmark.cli.common import (  # noqa: F401  (re-exported: the app and what the commands share)
    DEFAULT_WORKERS,
    EXIT_INVALID_INPUT,
    EXIT_REJECTED,
    app,
    data_app,
    err_console,
    list_app,
    resolve_ground_truth,
)
from benchmark.errors import BenchmarkError


def _register_commands() -> None:
    # imported for their side effect of adding commands; none imports torch or SUMO at module level
    from benchmark.cli import baselines, challenge, data, leaderboard, pipeline, scoring, serve, world  # noqa: F401

    _reflow_help(app)


def _reflow_help(group: typer.Typer) -> None:
    """Give every command its docstring as help with the line breaks inside paragraphs removed: the
    help renderer keeps them, so a paragraph wrapped at 100 columns in the source would break
    mid-sentence on a terminal of any other width."""
    for command in group.registered_commands:
        if command.help is None and command.callback is not None and command.callback.__doc__:
            paragraphs = inspect.cleandoc(command.callback.__doc__).split("\n\n")
            command.help = "\n\n".join(" ".join(p.split()) for p in paragraphs)
    for sub in group.registered_groups:
        if sub.typer_instance is not None:
            _reflow_help(sub.typer_instance)


def main() -> None:
    """Entry point of the ``bench`` console script."""
    from benchmark.optional import missing_module_error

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
