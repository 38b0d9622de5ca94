"""Finding submission files and naming entries."""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from benchmark.errors import BenchmarkError
from benchmark.text import clean_text

log = logging.getLogger(__name__)

SUBMISSION_SUFFIXES = (".npz", ".pb")
DEFAULT_SUBMISSIONS_DIR = Path("submissions")


def collect_submissions(paths: Sequence[str | Path] = ()) -> list[Path]:
    """The submission files named by ``paths``: files as given, folders searched (not recursively: a
    folder's subfolders are named in a logged warning, to be given as paths of their own).

    Args:
        paths: files and folders; empty means the ``submissions/`` folder.

    Returns:
        Unique files ending in ``.npz`` or ``.pb`` (in any case), in the order given (a folder's files sorted).

    Raises:
        BenchmarkError: a path does not exist, or nothing was found.
    """
    paths = list(paths) or [DEFAULT_SUBMISSIONS_DIR]
    found: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            found += folder_submissions(path)
            subfolders = sorted(p.name for p in path.iterdir() if p.is_dir() and not p.name.startswith("."))
            if subfolders:
                log.warning("%s: %d subfolder(s) not searched (%s); give them as paths to rank their files", path,
                            len(subfolders), ", ".join(subfolders))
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
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in SUBMISSION_SUFFIXES
                  and not p.name.startswith("."))


def display_name(metadata: Mapping[str, Any], path: Path) -> str:
    """"team / method" from the metadata when given, else the file stem."""
    parts = [str(metadata[k]).strip() for k in ("team", "method") if str(metadata.get(k, "")).strip()]
    return clean_text(" / ".join(parts) if parts else path.stem)


def unique_names(names: Sequence[str], ids: Sequence[str]) -> list[str]:
    """The display names, each followed by its entry id (the file name) where two entries share one: two
    files with the same team and method are told apart in every table."""
    shown = [n for n in names if n]
    return [f"{n} ({i})" if n and shown.count(n) > 1 else n for n, i in zip(names, ids, strict=True)]


def entry_ids(paths: Sequence[Path]) -> list[str]:
    """Unique entry ids: each file name, or its whole path where two files share a name."""
    names = [p.name for p in paths]
    return [p.name if names.count(p.name) == 1 else str(p) for p in paths]
