"""What every result file records about the code that produced it."""

from __future__ import annotations

import hashlib
import platform
import subprocess
from collections.abc import Sequence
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


def source_digest(root: Path, sources: Sequence[str]) -> str:
    """Hex sha256 over the Python sources named by ``sources`` under ``root``, each path with its bytes.

    Args:
        root: the package folder.
        sources: paths relative to ``root``: a ``.py`` file, or a folder (every ``.py`` file under it).
    """
    files = set()
    for name in sources:
        path = root / name
        files |= set(path.rglob("*.py")) if path.is_dir() else {path} if path.is_file() else set()
    digest = hashlib.sha256()
    for path in sorted(files):
        digest.update(f"{path.relative_to(root).as_posix()}|{path.stat().st_size}|".encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def provenance() -> dict[str, object]:
    """Schema version, package version, git commit and Python version, for result files."""
    return {
        "schema_version": SCHEMA_VERSION,
        "package_version": package_version(),
        "git_commit": git_commit(),
        "python": platform.python_version(),
    }
