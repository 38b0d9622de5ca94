"""Independent per-entry work spread over processes (results in input order, identical to a serial run)."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from benchmark.pools import process_pool

R = TypeVar("R")


def parallel_map(fn: Callable[..., R], jobs: Sequence[tuple[Any, ...]], workers: int | None = None) -> list[R]:
    """``[fn(*job) for job in jobs]``, in up to ``workers`` processes.

    Args:
        fn: a module-level function (it is pickled by reference).
        jobs: argument tuples; they and the results are pickled, so pass only what ``fn`` needs.
        workers: processes; None means one per CPU; 0 or 1 runs in this process.
    """
    workers = resolved_workers(workers)
    if workers <= 1 or len(jobs) <= 1:
        return [fn(*job) for job in jobs]
    with process_pool(min(workers, len(jobs))) as pool:  # stopped at once on an error or Ctrl-C
        return list(pool.map(fn, *zip(*jobs, strict=True)))


def resolved_workers(workers: int | None) -> int:
    """The number of processes ``workers`` means: one per CPU for None, at least 1."""
    return max(1, (os.cpu_count() or 1) if workers is None else workers)
