"""Printing for the commands: a console as wide as the output allows, and tables printed whole.

The width is ``COLUMNS`` when it is set, the terminal's width when stdout is a terminal, and
:data:`DEFAULT_WIDTH` otherwise (a pipe, a log file, CI), so that piped output is neither 80 columns
nor unbounded. A table is printed no narrower than it needs: when it is wider than the console, its
lines run past the edge rather than fold a name or cut a number.

When the reader of stdout goes away (``bench leaderboard ... | head -1``), what is printed after is
dropped and the command goes on: it still writes its files and exits as it would have.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from typing import IO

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
    """A console on stdout of :func:`output_width` columns that reads no markup into values it prints,
    and that survives a closed pipe (:class:`ReaderMayLeave`)."""
    return Console(file=ReaderMayLeave(sys.stdout), highlight=False, width=output_width())


class ReaderMayLeave:
    """A text stream written through to ``stream`` until its reader has gone (a closed pipe); then the
    rest is dropped, and the descriptor is pointed at the null device, so that neither this command's
    later output nor the interpreter's flush at exit fails."""

    def __init__(self, stream: IO[str]) -> None:
        self._stream = stream
        self.reader_gone = False

    def write(self, text: str) -> int:
        if not self.reader_gone:
            try:
                self._stream.write(text)
                self._stream.flush()  # a closed pipe shows here, not at some later write
            except BrokenPipeError:
                self._reader_left()
        return len(text)

    def flush(self) -> None:
        if not self.reader_gone:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._reader_left()

    def isatty(self) -> bool:
        return self._stream.isatty()

    def fileno(self) -> int:
        return self._stream.fileno()

    @property
    def encoding(self) -> str:
        return getattr(self._stream, "encoding", None) or "utf-8"

    def _reader_left(self) -> None:
        self.reader_gone = True
        try:
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, self._stream.fileno())
            os.close(null)
        except (OSError, ValueError, AttributeError):  # a stream without a descriptor (captured output)
            pass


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
