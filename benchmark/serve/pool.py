"""The server's scoring processes: started with the server, watched, replaced when one dies."""

from __future__ import annotations

import logging
import multiprocessing
import os

from sqlalchemy import Engine

from benchmark.serve.config import ServerConfig
from benchmark.serve.queue import requeue, work

log = logging.getLogger(__name__)


class WorkerPool:
    """``config.workers`` processes running :func:`benchmark.serve.queue.work` (spawned: nothing of the web
    server's state, sockets or locks is inherited)."""

    def __init__(self, config: ServerConfig, engine: Engine) -> None:
        self.config, self.engine = config, engine
        self._context = multiprocessing.get_context("spawn")
        self.processes: list[multiprocessing.process.BaseProcess] = []

    def _start_one(self) -> multiprocessing.process.BaseProcess:
        process = self._context.Process(target=work, args=(self.config, os.getpid()), daemon=True,
                                        name="bench-serve-worker")
        process.start()
        return process

    def start(self) -> None:
        """Start the workers."""
        self.processes = [self._start_one() for _ in range(self.config.workers)]

    def check(self) -> int:
        """Replace every worker that died, putting back in the queue what it was scoring; returns how many."""
        import socket

        replaced = 0
        for i, process in enumerate(self.processes):
            if process.is_alive():
                continue
            n = requeue(self.engine, f"{socket.gethostname()}:{process.pid}")
            log.warning("scoring worker %s exited (code %s); %d submission(s) requeued; starting another",
                        process.pid, process.exitcode, n)
            process.join(timeout=0)
            self.processes[i] = self._start_one()
            replaced += 1
        return replaced

    def alive(self) -> int:
        """How many workers are running."""
        return sum(p.is_alive() for p in self.processes)

    def stop(self) -> None:
        """Stop the workers (a row they were scoring is requeued when the server starts again)."""
        for process in self.processes:
            process.terminate()
        for process in self.processes:
            process.join(timeout=10)
        requeue(self.engine)
