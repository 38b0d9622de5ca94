"""Reading files into unvalidated arrays: the step before the checker.

Nothing here judges the content; it only gets the arrays out of a file safely, at a cost bounded by
:mod:`benchmark.formats.limits`. A file that cannot be read at all (missing, truncated, not an archive
or not a protobuf, or declaring more than the limits accept) raises :class:`UnreadableFileError`, a
one-line error naming the file. Anything readable is handed to the checker, together with the problems
found while reading (an object array, a member whose header declares an impossible shape, a
trajectory with the wrong number of points), so that every problem is reported in one pass.
"""

from __future__ import annotations

import lzma
import os
import struct
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.errors import BenchmarkError, InvalidInputError, Problem
from benchmark.formats import pb
from benchmark.formats.limits import (
    MAX_ID_CHARS,
    MAX_PB_MESSAGE_FIELDS,
    cap_text,
    max_pb_bytes,
    max_requests,
    size_text,
)
from benchmark.formats.npy import Header, Layout, header_problems, read_data, read_header
from benchmark.formats.types import MAX_MODES
from benchmark.formats.wire import LimitError, WireError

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
        unusable: names of arrays present in the file but not loaded (an object array, a header with
            a problem); their problems are in ``problems``.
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
    if suffix not in SUFFIXES and os.path.isdir(path):  # a folder named like a file is the reader's to refuse
        raise BenchmarkError(f"{os.fspath(path)} is a folder; expected a .npz or .pb file")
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


# what a corrupt archive raises from zipfile, its decompressors and NumPy's reader
_ARCHIVE_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    lzma.LZMAError,
    EOFError,
    OSError,
    ValueError,
    KeyError,
    NotImplementedError,  # a compression method zipfile does not implement
    RuntimeError,  # an encrypted member
    struct.error,
    OverflowError,
)


def read_npz(
    path: str | os.PathLike[str], what: str, layout: Layout, *, reference_n: int | None = None
) -> RawArrays:
    """The arrays of an ``.npz`` archive whose headers pass :func:`~benchmark.formats.npy.header_problems`.

    Every member's header is checked before any data is read; a member with a problem (unknown name,
    object dtype, impossible shape, more requests than the cap, too many bytes) is not read: its
    problems are returned and its name is in ``unusable``. The others are read with
    ``allow_pickle=False`` through a reader bounded by their declared size.

    Args:
        path: the ``.npz`` file.
        what: ``"submission"``, ``"ground truth"`` or ``"file"``, for messages.
        layout: the members the file may hold.
        reference_n: N of the ground truth the file will be checked against; it caps N (see
            :func:`~benchmark.formats.limits.max_requests`).

    Raises:
        UnreadableFileError: missing, truncated, corrupt or not an ``.npz`` archive.
    """
    source = _check_readable(path, what)
    if not zipfile.is_zipfile(source):
        raise unreadable(what, source, "not an .npz archive (truncated, or another kind of file)")
    limit, why = max_requests(reference_n), cap_text(reference_n)
    arrays: dict[str, Any] = {}
    problems: list[Problem] = []
    unusable: set[str] = set()
    try:
        with zipfile.ZipFile(source) as archive:
            members = _members(archive, what, source)
            readable: dict[str, tuple[zipfile.ZipInfo, Header]] = {}
            for name, info in members.items():
                spec = layout.spec(name)
                if spec is None:
                    problems.append(layout.unknown(name, source))
                    unusable.add(name)
                    continue
                header = _header(archive, info, what, source)
                found = header_problems(name, header, spec, limit, why, source)
                if found:
                    problems += found
                    unusable.add(name)
                elif info.file_size < header.data_offset + header.nbytes:
                    declared = size_text(header.data_offset + header.nbytes)
                    reason = f"{info.filename!r} holds {size_text(info.file_size)} but its header declares {declared}"
                    raise unreadable(what, source, f"truncated or corrupt .npz archive ({reason})")
                else:
                    readable[name] = (info, header)
            for name, (info, header) in readable.items():
                with archive.open(info) as stream:
                    arrays[name] = read_data(stream, header)
    except UnreadableFileError:
        raise
    except _ARCHIVE_ERRORS as error:
        reason = " ".join(f"{type(error).__name__}: {error}".split())
        raise unreadable(what, source, f"truncated or corrupt .npz archive ({reason})") from None
    return RawArrays(source, arrays, tuple(problems), frozenset(unusable))


def npz_names(path: str | os.PathLike[str], what: str) -> list[str]:
    """The array names of an ``.npz`` archive (member names without ``.npy``), reading no data.

    Raises:
        UnreadableFileError: missing, corrupt or not an ``.npz`` archive.
    """
    source = _check_readable(path, what)
    if not zipfile.is_zipfile(source):
        raise unreadable(what, source, "not an .npz archive (truncated, or another kind of file)")
    try:
        with zipfile.ZipFile(source) as archive:
            return list(_members(archive, what, source))
    except _ARCHIVE_ERRORS as error:
        reason = " ".join(f"{type(error).__name__}: {error}".split())
        raise unreadable(what, source, f"truncated or corrupt .npz archive ({reason})") from None


def _members(archive: zipfile.ZipFile, what: str, source: str) -> dict[str, zipfile.ZipInfo]:
    """Array name -> member, as ``np.load`` names them (``x.npy`` is ``x``); a name twice is unreadable."""
    members: dict[str, zipfile.ZipInfo] = {}
    for info in archive.infolist():
        name = info.filename[: -len(".npy")] if info.filename.endswith(".npy") else info.filename
        if name in members:
            raise unreadable(what, source, f"the archive holds array {name!r} twice")
        members[name] = info
    return members


def _header(archive: zipfile.ZipFile, info: zipfile.ZipInfo, what: str, source: str) -> Header:
    with archive.open(info) as stream:
        try:
            return read_header(stream)
        except ValueError as error:
            reason = f"member {info.filename!r} is not an .npy array ({error})"
            raise unreadable(what, source, f"truncated or corrupt .npz archive ({reason})") from None


def read_pb(
    path: str | os.PathLike[str], what: str, coord_dtype: type = np.float32, *, reference_n: int | None = None
) -> RawArrays:
    """The arrays of a ``Submission`` protobuf file, with one problem per trajectory of wrong length.

    The file is refused before parsing when it is larger than
    :func:`~benchmark.formats.limits.max_pb_bytes` allows, and while parsing when it holds more
    requests than :func:`~benchmark.formats.limits.max_requests`, a scene id longer than
    ``MAX_ID_CHARS`` characters (as UTF-8 bytes, four each) or a message of more than
    ``MAX_PB_MESSAGE_FIELDS`` fields. Modes beyond ``MAX_MODES`` per request are counted
    (``decoded.mode_counts``), not decoded.

    Args:
        path: the ``.pb`` file.
        what: ``"submission"``, ``"ground truth"`` or ``"file"``, for messages.
        coord_dtype: dtype of the trajectories (the file stores doubles).
        reference_n: N of the ground truth the file will be checked against; it caps N and the size.

    Raises:
        UnreadableFileError: missing, truncated, not a ``Submission`` message, or over a limit.
    """
    source = _check_readable(path, what)
    size, cap = os.path.getsize(source), max_pb_bytes(reference_n)
    if size > cap:
        where = "MAX_PB_BYTES" if reference_n is None else "MAX_PB_BYTES_PER_REQUEST per request it may hold"
        reason = (
            f"the file is {size} bytes ({size_text(size)}); at most {cap} are read ({where} in "
            "benchmark/formats/limits.py)"
        )
        raise unreadable(what, source, reason)
    limits = pb.DecodeLimits(max_requests(reference_n), MAX_MODES, 4 * MAX_ID_CHARS, MAX_PB_MESSAGE_FIELDS)
    try:
        decoded = pb.read_predictions(source, coord_dtype, limits)
    except WireError as error:
        raise unreadable(what, source, f"truncated or not a Shifts Submission protobuf ({error})") from None
    except LimitError as error:
        why = {
            "max_requests": cap_text(reference_n),
            "max_id_bytes": "4 x MAX_ID_CHARS in benchmark/formats/limits.py",
            "max_message_fields": "MAX_PB_MESSAGE_FIELDS in benchmark/formats/limits.py",
        }[error.limit]
        raise unreadable(what, source, f"it holds {error}: over the limit of {why}") from None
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
