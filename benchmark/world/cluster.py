"""Generation on a Dask distributed cluster: the districts and runs become tasks of its workers.

Without a cluster, :func:`benchmark.world.generate.generate` spreads its tasks over local processes;
with ``cluster=ADDRESS`` it hands the same tasks, unchanged, to the workers of a running Dask
scheduler (``dask scheduler`` and ``dask worker``, dask-jobqueue on a batch system, a Kubernetes
operator, ...). Nothing else changes: every task writes into ``<root>/.staging`` and commits with
an atomic rename, and the client assembles the split folders in sorted scene-id order, so the bytes
do not depend on how many workers or machines ran the tasks.

Two things must hold on every worker, and each task checks both before it starts (an error names the
worker's host): the output folder is on storage the worker reaches at the same path (its view of
``.staging/plan.json`` is the client's), and it runs the same versions of SUMO, numpy, protobuf,
Python and this package (the same sources of ``benchmark/``) on the same architecture (otherwise the
scenes could differ in their bytes).

Dask is an optional extra (``pip install 'shifts-bench[cluster]'``); this module imports it only
inside :func:`connect`.
"""

from __future__ import annotations

import contextlib
import hashlib
import platform
import socket
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future
from functools import cache
from pathlib import Path
from typing import Any

from benchmark.errors import BenchmarkError

AUTO = "auto"  # the scheduler that Dask's own configuration names (DASK_SCHEDULER_ADDRESS, ~/.config/dask)
PLAN_FILE = "plan.json"


@cache
def _versions() -> dict[str, str | None]:
    import google.protobuf
    import numpy

    from benchmark.provenance import package_version
    from benchmark.world.sumo_tools import sumo_version

    return {"shifts-bench": package_version(), "benchmark code": _code_digest(), "sumo": sumo_version(),
            "numpy": numpy.__version__, "protobuf": google.protobuf.__version__,
            "python": platform.python_version(), "machine": platform.machine()}


def _code_digest() -> str:
    """sha256 (12 hex digits) of the sources of the ``benchmark`` package this process imports from:
    equal code whether installed or in a checkout, committed or not."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(f"{path.relative_to(root).as_posix()}\n".encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def worker_facts(staging: Path) -> dict[str, str | None]:
    """What must agree between the client and a worker: the versions that decide the bytes of a scene,
    and the sha256 of ``<staging>/plan.json`` as this machine sees it (None when it cannot read it)."""
    try:
        plan: str | None = hashlib.sha256((staging / PLAN_FILE).read_bytes()).hexdigest()
    except OSError:
        plan = None
    return {**_versions(), "plan": plan}


def check_facts(expected: dict[str, str | None], found: dict[str, str | None], staging: Path, host: str) -> None:
    """Raise when a worker's :func:`worker_facts` differ from the client's.

    Raises:
        BenchmarkError: naming the host and every difference.
    """
    if found["plan"] != expected["plan"]:
        seen = "cannot read" if found["plan"] is None else "sees another"
        raise BenchmarkError(
            f"worker on {host} {seen} {staging / PLAN_FILE}: the output folder must be on storage every "
            "worker reaches at the same path as the client (a shared file system)")
    differ = [f"{k} {found.get(k)} (client {v})" for k, v in expected.items() if k != "plan" and found.get(k) != v]
    if differ:
        raise BenchmarkError(
            f"worker on {host} runs {', '.join(differ)}: every worker needs the client's versions for "
            "byte-identical scenes")


def run_checked(fn: Callable[..., Any], expected: dict[str, str | None], staging: Path, *args: Any) -> Any:
    """On a worker: check :func:`worker_facts` against the client's, then return ``fn(*args)``."""
    check_facts(expected, worker_facts(staging), staging, socket.gethostname())
    return fn(*args)


class CheckedExecutor(Executor):
    """Submits each call through :func:`run_checked` to a Dask client's executor.

    The client's facts are taken at the first submission, when the plan is written.
    """

    def __init__(self, inner: Executor, staging: Path) -> None:
        self._inner, self._staging = inner, staging
        self._expected: dict[str, str | None] | None = None

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        if self._expected is None:
            self._expected = worker_facts(self._staging)
            if self._expected["plan"] is None:
                raise BenchmarkError(f"{self._staging / PLAN_FILE} is missing: the plan is written before any task")
        return self._inner.submit(run_checked, fn, self._expected, self._staging, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._inner.shutdown(wait=wait and not cancel_futures)


@contextlib.contextmanager
def connect(address: str, staging: Path, timeout_s: float = 30.0) -> Iterator[tuple[Executor, int]]:
    """A connection to a running Dask scheduler, as an executor of generation tasks.

    Args:
        address: the scheduler's address (``tcp://host:8786``), the path of a scheduler file
            (``dask scheduler --scheduler-file``), or ``"auto"`` for the scheduler of Dask's
            configuration (``DASK_SCHEDULER_ADDRESS``).
        staging: the generation's staging folder, whose plan every task checks it can see.
        timeout_s: how long to try to reach the scheduler.

    Yields:
        (executor, worker threads connected now). Tasks wait for workers when none is connected yet.

    Raises:
        MissingDependencyError: when the cluster extra is not installed.
        BenchmarkError: when the scheduler cannot be reached, or ``"auto"`` finds none configured.
    """
    from benchmark.optional import require

    require("cluster", purpose="generation on a cluster (--cluster)")
    import dask
    from distributed import Client

    if address == AUTO:
        configured = dask.config.get("scheduler-address", None)
        if not configured:
            raise BenchmarkError("--cluster auto: Dask's configuration names no scheduler; set "
                                 "DASK_SCHEDULER_ADDRESS=tcp://HOST:8786 or give the address")
        address = str(configured)
    try:
        if Path(address).is_file():
            client = Client(scheduler_file=address, timeout=timeout_s, set_as_default=False)
        else:
            client = Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError) as error:
        raise BenchmarkError(f"cannot reach the Dask scheduler at {address}: {error}") from None
    try:
        threads = sum(client.nthreads().values())
        # pure=False: every task runs, none is taken for another with equal arguments
        yield CheckedExecutor(client.get_executor(pure=False), staging), threads
    finally:
        client.close()
