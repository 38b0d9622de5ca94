"""The ``bench`` command line: each command parses, calls one library function and renders.

Commands live in one module per room (scoring, data, baselines, leaderboard), each registering on the
app of :mod:`benchmark.cli.common`; this module registers them all and turns the library's
:class:`~benchmark.errors.BenchmarkError` into a message and exit code 2.
A command that needs an optional module which is not installed says which extra to install (exit 2).

Exit codes: 0 success; 2 invalid input or options, or a missing optional dependency; 3 a leaderboard or
report that ranked the valid submissions and rejected others (listed in its output); 130 interrupted
(Ctrl-C), 143 terminated (SIGTERM), each with one line and, where a command resumes, how.
"""

from __future__ import annotations

import functools
import inspect
import sys
from collections.abc import Callable, Iterator
from typing import Any

import typer

from benchmark.cli.common import (  # noqa: F401  (re-exported: the app and what the commands share)
    DEFAULT_WORKERS,
    EXIT_INVALID_INPUT,
    EXIT_REJECTED,
    app,
    data_app,
    err_console,
    interrupted,
    list_app,
    resolve_ground_truth,
    sigterm_interrupts,
)
from benchmark.errors import BenchmarkError


def _register_commands() -> None:
    # imported for their side effect of adding commands; none imports torch or SUMO at module level
    from benchmark.cli import baselines, challenge, data, leaderboard, pipeline, scoring, serve, world  # noqa: F401

    for command in _commands(app):
        _reflow_help(command)
        if command.callback is not None and not hasattr(command.callback, "ends_interrupts"):
            command.callback = _one_line_on_interrupt(command.callback)


def _commands(group: typer.Typer) -> Iterator[Any]:
    """Every registered command of ``group`` and of its sub-groups (typer's CommandInfo records)."""
    yield from group.registered_commands
    for sub in group.registered_groups:
        if sub.typer_instance is not None:
            yield from _commands(sub.typer_instance)


def _reflow_help(command: Any) -> None:
    """Give a command its docstring as help with the line breaks inside paragraphs removed: the help
    renderer keeps them, so a paragraph wrapped at 100 columns in the source would break mid-sentence on
    a terminal of any other width."""
    if command.help is None and command.callback is not None and command.callback.__doc__:
        paragraphs = inspect.cleandoc(command.callback.__doc__).split("\n\n")
        command.help = "\n\n".join(" ".join(p.split()) for p in paragraphs)


def _one_line_on_interrupt(callback: Callable[..., Any]) -> Callable[..., Any]:
    """``callback`` ending on Ctrl-C or SIGTERM with the line "interrupted" and exit 130 or 143 (typer
    itself would exit 130 without a word); a command that can resume says how itself
    (:func:`benchmark.cli.common.resumable`)."""

    @functools.wraps(callback)
    def run(*args: Any, **kwargs: Any) -> Any:
        try:
            return callback(*args, **kwargs)
        except KeyboardInterrupt as error:
            raise interrupted(error) from None

    run.ends_interrupts = True  # type: ignore[attr-defined]
    return run


def main() -> None:
    """Entry point of the ``bench`` console script."""
    from benchmark.optional import missing_module_error

    try:
        with sigterm_interrupts():
            _register_commands()
            # built here rather than inside app(), whose Ctrl-C handling would end it without a word
            command = typer.main.get_command(app)
            command()
    except BenchmarkError as error:
        err_console.print(f"error: {error}", markup=False, soft_wrap=True)
        sys.exit(EXIT_INVALID_INPUT)
    except ImportError as error:  # an optional module imported deep inside a command
        advice = missing_module_error(error, "this command")
        if advice is None:
            raise
        err_console.print(f"error: {advice}", markup=False, soft_wrap=True)
        sys.exit(EXIT_INVALID_INPUT)
    except KeyboardInterrupt as error:
        sys.exit(interrupted(error).exit_code)
