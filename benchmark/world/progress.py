"""Progress of a generation: the callback's type, and rich bars on stderr (stdout stays clean for results)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

ProgressFn = Callable[[str, int, int], None]  # (stage, done, total)

_LABELS = {"districts": "building districts", "runs": "simulating runs", "assemble": "assembling splits"}


@contextlib.contextmanager
def rich_progress() -> Iterator[ProgressFn]:
    """A ``progress(stage, done, total)`` callback drawing one bar per stage."""
    bars = Progress(
        TextColumn("{task.description:<18}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
        TimeRemainingColumn(), console=Console(stderr=True),
    )
    tasks: dict[str, int] = {}

    def report(stage: str, done: int, total: int) -> None:
        if stage not in tasks:
            tasks[stage] = bars.add_task(_LABELS.get(stage, stage), total=total)
        bars.update(tasks[stage], completed=done, total=total)

    with bars:
        yield report
