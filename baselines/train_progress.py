"""The training loop's progress: rich bars on a terminal, a line every tenth of an epoch in a log file."""

from __future__ import annotations

import time
from typing import Any

import torch


SHOW_EVERY = 20  # steps between two loss readings of the progress bar (each one waits for the device)


def show_step(loop: Any, task: Any, epoch: int, done_steps: int, values: torch.Tensor, start: float) -> None:
    """Advances the epoch's bar, reading the loss every :data:`SHOW_EVERY` steps; without a live bar (a log
    file), a line every tenth of an epoch instead."""
    bars, steps = loop.bars, loop.steps_per_epoch
    tenth = done_steps % max(1, steps // 10) == 0
    if done_steps % SHOW_EVERY == 1 or tenth or done_steps == steps:
        loss = float(values[0])
        bars.update(task, advance=1, loss=loss)
    else:
        bars.update(task, advance=1)
        return
    if not bars.console.is_terminal and tenth:
        rate = done_steps * loop.config.global_batch_size / (time.perf_counter() - start)
        bars.console.print(f"epoch {epoch + 1}/{loop.config.epochs}: {done_steps}/{steps} "
                           f"steps, loss {loss:.3f}, {rate:.0f} samples/s",
                           markup=False, highlight=False, soft_wrap=True)



def progress_bars() -> Any:
    """Rich progress bars of the training loop, on stderr."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    TextColumn("loss {task.fields[loss]:.3f}"), console=Console(stderr=True))
