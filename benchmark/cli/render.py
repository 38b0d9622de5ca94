"""Printing for the commands: a console as wide as the output allows, and tables printed whole.

The width is ``COLUMNS`` when it is set, the terminal's width when stdout is a terminal, and
:data:`DEFAULT_WIDTH` otherwise (a pipe, a log file, CI), so that piped output is neither 80 columns
nor unbounded. A table is printed no narrower than it needs: when it is wider than the console, its
lines run past the edge rather than fold a name or cut a number.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable

from rich.console import Console, RenderableType
from rich.measure import Measurement

DEFAULT_WIDTH = 100  # characters per line when stdout is not a terminal and COLUMNS is unset
_UNBOUNDED = 1 << 16  # the width a table is measured in: wide enough for any table


def output_width() -> int:
    """``COLUMNS`` (a positive integer), else the terminal's width when stdout is one, else DEFAULT_WIDTH."""
    columns = os.environ.get("COLUMNS", "").strip()
    if columns.isdigit() and int(columns) > 0:
        return int(columns)
    try:
        if sys.stdout.isatty():
            return os.get_terminal_size(sys.stdout.fileno()).columns
    except (OSError, ValueError, AttributeError):  # stdout replaced by an object without a descriptor
        pass
    return DEFAULT_WIDTH


def stdout_console() -> Console:
    """A console on stdout of :func:`output_width` columns that reads no markup into values it prints."""
    return Console(highlight=False, width=output_width())


def needed_width(console: Console, renderable: RenderableType) -> int:
    """The width ``renderable`` takes when nothing in it is folded (a table: the sum of its widest cells)."""
    return Measurement.get(console, console.options.update_width(_UNBOUNDED), renderable).maximum


def print_whole(console: Console, renderables: Iterable[RenderableType]) -> None:
    """Print each renderable at the console's width, or wider where it needs more: nothing is folded or cut."""
    width = console.width
    for renderable in renderables:
        console.width = max(width, needed_width(console, renderable))
        try:
            console.print(renderable)
        finally:
            console.width = width
