"""Reading files into unvalidated arrays: the step before the checker.

Nothing here judges the content; it only gets the arrays out of a file safely. A file that cannot
be read at all (missing, truncated, not an archive or not a protobuf) raises
:class:`UnreadableFileError`, a one-line error naming the file. Anything readable is handed to the
checker, together with the problems found while reading (an object array, a trajectory with the
wrong number of points), so that every problem is reported in one pass.
"""

from __future__ import annotations

import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.errors import BenchmarkError, InvalidInputError, Problem
from benchmark.formats import pb
from benchmark.formats.wire import WireError

SUFFIXES = (".npz", ".pb")


class UnreadableFileError(InvalidInputError):
    """A file that cannot be read at all; ``str()`` is one line naming the file and the reason."""

    def __str__(self) -> str:
        return "; ".join(p.message for p in self.problems)


def unreadable(what: str, source: str, reason: str) -> UnreadableFileError:
    """An :class:`UnreadableFileError` with one problem of kind ``"unreadable"``."""
    return UnreadableFileError(source, [Problem("unreadable", f"cannot read {what} {source}: {reason}")])


@dataclass(frozen=True, eq=False)
class RawArrays:
    """Arrays as found in a file, before any check.

    Attributes:
        source: the file (or ``"<arrays>"``), named in every message.
        arrays: name -> array (or, for ``metadata`` given in memory, a mapping).
        problems: problems already found while reading.
        unusable: names of arrays present in the file but not loadable (object arrays).
        decoded: the decoded protobuf content, when the file was a ``.pb``.
    """

    source: str
    arrays: dict[str, Any]
    problems: tuple[Problem, ...] = ()
    unusable: frozenset[str] = frozenset()
    decoded: pb.DecodedPredictions | None = field(default=None)


def file_format(path: str | os.PathLike[str]) -> str:
    """``".npz"`` or ``".pb"`` from the file name; anything else raises a one-line error."""
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise BenchmarkError(f"file type of {os.fspath(path)} must be .npz or .pb; got {suffix or 'no suffix'!r}")
    return suffix


def _check_readable(path: str | os.PathLike[str], what: str) -> str:
    source = os.fspath(path)
    if not os.path.exists(source):
        raise unreadable(what, source, "no such file")
    if os.path.isdir(source):
        raise unreadable(what, source, "it is a directory")
    return source


def read_npz(path: str | os.PathLike[str], what: str) -> RawArrays:
    """Every array of an ``.npz`` archive, loaded with ``allow_pickle=False``.

    An object array is never unpickled: it becomes a problem of kind ``"dtype"`` naming the array.

    Raises:
        UnreadableFileError: missing, truncated or not an ``.npz`` archive.
    """
    source = _check_readable(path, what)
    if not zipfile.is_zipfile(source):
        raise unreadable(what, source, "not an .npz archive (truncated, or another kind of file)")
    arrays: dict[str, Any] = {}
    problems: list[Problem] = []
    unusable: set[str] = set()
    try:
        with np.load(source, allow_pickle=False) as archive:
            for name in archive.files:
                try:
                    arrays[name] = archive[name]
                except ValueError as error:
                    if "allow_pickle" not in str(error):
                        raise
                    unusable.add(name)
                    problems.append(
                        Problem(
                            "dtype",
                            f"{name} must not be an object array (dtype=object) in {source}; save it with a plain "
                            f"dtype, e.g. np.asarray(values, dtype=str) for ids; object arrays are never unpickled",
                        )
                    )
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, KeyError) as error:
        raise unreadable(what, source, f"truncated or corrupt .npz archive ({type(error).__name__}: {error})") from None
    return RawArrays(source, arrays, tuple(problems), frozenset(unusable))


def read_pb(path: str | os.PathLike[str], what: str, coord_dtype: type = np.float32) -> RawArrays:
    """The arrays of a ``Submission`` protobuf file, with one problem per trajectory of wrong length.

    Raises:
        UnreadableFileError: missing, truncated or not a ``Submission`` message.
    """
    source = _check_readable(path, what)
    try:
        decoded = pb.read_predictions(source, coord_dtype)
    except WireError as error:
        raise unreadable(what, source, f"truncated or not a Shifts Submission protobuf ({error})") from None
    except OSError as error:
        raise unreadable(what, source, str(error)) from None
    problems = []
    bad = decoded.mode_mask & (decoded.point_counts != decoded.trajectories.shape[2])
    for i, k in zip(*np.nonzero(bad)):
        problems.append(
            Problem(
                "horizon",
                f"trajectory of mode {int(k)} must have 25 points (5 s at 5 Hz); got {int(decoded.point_counts[i, k])}",
                (str(decoded.scene_id[i]), int(decoded.track_id[i])),
            )
        )
    arrays = {
        "scene_id": decoded.scene_id,
        "track_id": decoded.track_id,
        "trajectories": decoded.trajectories,
        "weights": decoded.weights,
        "uncertainty": decoded.uncertainty,
        "is_ood": decoded.is_ood,
        "mode_mask": decoded.mode_mask,
    }
    return RawArrays(source, arrays, tuple(problems), decoded=decoded)
