"""What every result file records about the code that produced it."""

from __future__ import annotations

import platform
import subprocess
from functools import cache
from importlib import metadata
from pathlib import Path

SCHEMA_VERSION = 1  # of every JSON result the harness writes; bump on an incompatible change


@cache
def package_version() -> str:
    """The installed version of this package, or ``"0+unknown"`` when run from a bare tree."""
    try:
        return metadata.version("shifts-bench")
    except metadata.PackageNotFoundError:
        return "0+unknown"


@cache
def git_commit() -> str | None:
    """The commit of the source tree the package runs from, when it is a git checkout."""
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and commit else None


def provenance() -> dict[str, object]:
    """Schema version, package version, git commit and Python version, for result files."""
    return {
        "schema_version": SCHEMA_VERSION,
        "package_version": package_version(),
        "git_commit": git_commit(),
        "python": platform.python_version(),
    }
