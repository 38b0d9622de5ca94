"""Worker process pools that end cleanly.

On an error or an interrupt (Ctrl-C, SIGTERM) inside the pool's block, the workers are terminated at
once, the work not yet started is dropped, and no thread of the pool prints a traceback. Workers ignore
Ctrl-C (a terminal sends it to the whole process group): the parent stops them.

Workers started with ``spawn`` import the main script again. A script that starts a generation outside
an ``if __name__ == "__main__":`` block would start it again in every worker; :func:`stop_reimported_main`
ends such a worker at once, and the pool then raises :class:`WorkersDidNotStart` saying how to fix the
script, instead of waiting for ever.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from benchmark.errors import BenchmarkError

REIMPORTED_MAIN_EXIT = 87  # the exit code of a worker stopped by stop_reimported_main
GUARD_ADVICE = ('put the calls of the script under `if __name__ == "__main__":` (worker processes are started '
                'with spawn and import the main script again), or pass workers=1')


class WorkersDidNotStart(BenchmarkError):
    """The worker processes of a pool could not start (the message says why and what to do)."""


def stop_reimported_main() -> None:
    """End this process when it is a worker importing the main script again (it calls, at the top level of
    that script, something that starts workers); its pool then raises :class:`WorkersDidNotStart`.

    Call it first in any function that holds a lock or starts workers. Outside a worker's start it does
    nothing. (The test is the one :mod:`multiprocessing` makes before it refuses to start a process.)
    """
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise SystemExit(REIMPORTED_MAIN_EXIT)


def check_spawn_can_start() -> None:
    """Raise :class:`WorkersDidNotStart` when spawned workers could not import the main script: it was
    read from standard input, so there is no file to import again."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if getattr(main, "__spec__", None) is None and path is not None and not os.path.isfile(path):
        raise WorkersDidNotStart(f"worker processes cannot start from a script read from {path}: save it to a file "
                                 f"and {GUARD_ADVICE}")


def _ignore_interrupts() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def process_pool(workers: int, *, spawn: bool = False) -> Iterator[ProcessPoolExecutor]:
    """A ``ProcessPoolExecutor`` of ``workers`` processes, stopped at once when its block raises.

    Args:
        workers: processes (at least 1).
        spawn: start them with ``spawn`` (fresh interpreters) instead of the platform's default.

    Raises:
        WorkersDidNotStart: a worker ended while starting because the main script starts workers outside
            its ``__main__`` block, or the script was read from standard input.
    """
    if spawn:
        check_spawn_can_start()
    context = multiprocessing.get_context("spawn") if spawn else None
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_ignore_interrupts)
    try:
        yield pool
    except BaseException as error:
        exit_codes = _terminate(pool)
        if isinstance(error, BrokenProcessPool) and REIMPORTED_MAIN_EXIT in exit_codes:
            raise WorkersDidNotStart(f"the worker processes stopped while starting: the main script starts "
                                     f"workers when it is imported; {GUARD_ADVICE}") from None
        raise
    pool.shutdown(wait=True)


def _terminate(pool: ProcessPoolExecutor) -> list[int | None]:
    """Terminate the pool's workers and wait for its threads; the workers' exit codes.

    No future is cancelled here: the pool's own thread marks the unfinished ones failed once it sees the
    workers gone, and a cancelled one would make that thread raise (Python 3.11).
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())  # shutdown() forgets them
    for process in processes:
        process.terminate()
    pool.shutdown(wait=True)
    return [process.exitcode for process in processes]
