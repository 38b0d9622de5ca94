"""Locating and running the SUMO binaries and tools shipped by the ``eclipse-sumo`` wheel."""

from __future__ import annotations

import os
import subprocess
import sys
from functools import cache
from pathlib import Path

from benchmark.errors import BenchmarkError


@cache
def sumo_home() -> Path:
    """SUMO_HOME of the installed ``eclipse-sumo`` package.

    Raises:
        BenchmarkError: when the simulator is not installed (``pip install shifts-bench[sim]``).
    """
    try:
        import sumo  # the eclipse-sumo wheel
    except ImportError:
        raise BenchmarkError(
            "the simulated benchmark needs Eclipse SUMO; install it with pip install 'shifts-bench[sim]'"
        ) from None
    return Path(sumo.SUMO_HOME)


def binary(name: str) -> str:
    """Path of a SUMO binary (``sumo``, ``netgenerate``, ``netconvert``, ``duarouter``)."""
    path = sumo_home() / "bin" / name
    if not path.exists():
        raise BenchmarkError(f"SUMO binary {name!r} not found at {path}")
    return str(path)


def tool(name: str) -> str:
    """Path of a SUMO python tool such as ``randomTrips.py``."""
    path = sumo_home() / "tools" / name
    if not path.exists():
        raise BenchmarkError(f"SUMO tool {name!r} not found at {path}")
    return str(path)


@cache
def sumo_version() -> str:
    """Version string of the SUMO binaries, e.g. ``"1.28.0"``."""
    out = subprocess.run([binary("sumo"), "--version"], capture_output=True, text=True, check=False)
    first = out.stdout.splitlines()[0] if out.stdout else ""
    # "Eclipse SUMO sumo 1.28.0" -> last word
    return first.split()[-1] if first else "unknown"


def run_checked(args: list[str], cwd: Path, what: str) -> None:
    """Run one SUMO program in ``cwd``; raise with the tail of its messages when it fails.

    Python tools run with this interpreter; SUMO_HOME is set so that they find their siblings.
    """
    if args[0].endswith(".py"):
        args = [sys.executable, *args]
    env = dict(os.environ, SUMO_HOME=str(sumo_home()))
    out = subprocess.run(args, cwd=cwd, capture_output=True, text=True, env=env, check=False)
    if out.returncode != 0:
        tail = " | ".join((out.stderr or out.stdout).strip().splitlines()[-3:])
        raise BenchmarkError(f"{what} failed (exit {out.returncode}): {tail}")
