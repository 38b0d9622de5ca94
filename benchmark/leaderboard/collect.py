"""Finding submission files and naming entries."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from benchmark.errors import BenchmarkError
from benchmark.text import clean_text

SUBMISSION_SUFFIXES = (".npz", ".pb")
DEFAULT_SUBMISSIONS_DIR = Path("submissions")


def collect_submissions(paths: Sequence[str | Path] = ()) -> list[Path]:
    """The submission files named by ``paths``: files as given, folders searched (not recursively).

    Args:
        paths: files and folders; empty means the ``submissions/`` folder.

    Returns:
        Unique files ending in ``.npz`` or ``.pb``, in the order given (a folder's files sorted).

    Raises:
        BenchmarkError: a path does not exist, or nothing was found.
    """
    paths = list(paths) or [DEFAULT_SUBMISSIONS_DIR]
    found: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            found += folder_submissions(path)
        elif path.is_file():
            found.append(path)
        else:
            raise BenchmarkError(f"submission path {str(path)!r} does not exist")
    unique = list(dict.fromkeys(p.resolve() for p in found))
    if not unique:
        raise BenchmarkError(
            f"no submission files (*{', *'.join(SUBMISSION_SUFFIXES)}) found in {', '.join(map(str, paths))}"
        )
    return unique


def folder_submissions(folder: Path) -> list[Path]:
    """The submission files (``.npz``, ``.pb``) directly in ``folder``, sorted; hidden files left out."""
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix in SUBMISSION_SUFFIXES
                  and not p.name.startswith("."))


def display_name(metadata: Mapping[str, Any], path: Path) -> str:
    """"team / method" from the metadata when given, else the file stem."""
    parts = [str(metadata[k]).strip() for k in ("team", "method") if str(metadata.get(k, "")).strip()]
    return clean_text(" / ".join(parts) if parts else path.stem)


def entry_ids(paths: Sequence[Path]) -> list[str]:
    """Unique entry ids: each file name, or its whole path where two files share a name."""
    names = [p.name for p in paths]
    return [p.name if names.count(p.name) == 1 else str(p) for p in paths]
