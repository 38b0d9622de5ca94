"""The ``.npy`` members of an ``.npz`` archive: headers checked before data, data read within bounds.

An ``.npy`` member starts with a header declaring its dtype and shape (NumPy's format, versions 1.0
and 2.0). Every header of an archive is read and checked against the expected :class:`Layout` (dtype
kinds, rank, fixed sizes such as T = 25, K <= 25 modes, N against a cap, decompressed bytes against
:data:`~benchmark.formats.limits.MAX_MEMBER_BYTES`) before any data is read, so that a small file
declaring gigabytes costs no more than its header. A member that passes is then read through a
reader that stops at the size its header declares.

Only the header's plausibility is judged here; the exact dtypes, shapes against each other, values and
keys are the checkers' (:mod:`benchmark.formats.validate`, :mod:`benchmark.formats.ground_truth`).
"""

from __future__ import annotations

import io
import math
import struct
import tokenize
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import IO

import numpy as np

from benchmark.errors import Problem
from benchmark.formats.limits import MAX_ID_CHARS, MAX_MEMBER_BYTES, size_text
from benchmark.formats.types import HORIZON_STEPS, MAX_MODES

NUMERIC = "biuf"  # a numeric member of another numeric dtype is loaded: the checker names the dtype it needs
TEXT = "US"
_NUMERIC_ITEMSIZE = 8  # float64, int64: the widest numeric dtype a checker accepts
# magic string and version, header length, and the longest header NumPy parses (its max_header_size):
# the header is read through a reader that stops there, as NumPy reads the whole declared length first
_MAX_HEADER_BYTES = 8 + 4 + 10_000
# what NumPy's header parser raises on a malformed header (it tokenizes headers written by Python 2)
_HEADER_ERRORS = (ValueError, TypeError, SyntaxError, RecursionError, OverflowError, struct.error, tokenize.TokenError)


@dataclass(frozen=True)
class ArraySpec:
    """What the header of one member may declare.

    Attributes:
        dims: one entry per axis: ``"N"`` (requests, capped), ``"K"`` (modes, at most 25) or a fixed size.
        kinds: accepted dtype kinds (``numpy.dtype.kind``), e.g. ``"biuf"`` or ``"US"``.
        expected: the dtype a checker wants, for messages, e.g. ``"dtype float32"``.
        max_chars: for string dtypes, the most characters per element.
    """

    dims: tuple[str | int, ...]
    kinds: str
    expected: str
    max_chars: int = MAX_ID_CHARS

    @property
    def shape_text(self) -> str:
        """The expected shape as written in messages: ``"(N, K, 25, 2)"``, ``"(N,)"``, ``"()"``."""
        if len(self.dims) == 1:
            return f"({self.dims[0]},)"
        return "(" + ", ".join(str(d) for d in self.dims) + ")"


@dataclass(frozen=True)
class Layout:
    """The members an archive may hold.

    Attributes:
        what: the kind of file in messages, e.g. ``"a submission"``, ``"ground truth"``.
        arrays: member name (without ``.npy``) -> its spec.
        prefix: names starting with it (and longer) are columns of ``prefixed`` spec, e.g. ``"tag_"``.
        prefixed: spec of those columns.
    """

    what: str
    arrays: Mapping[str, ArraySpec]
    prefix: str | None = None
    prefixed: ArraySpec | None = field(default=None)

    def spec(self, name: str) -> ArraySpec | None:
        """The spec of member ``name``, or None when the layout has no such member."""
        if name in self.arrays:
            return self.arrays[name]
        if self.prefix is not None and name.startswith(self.prefix) and len(name) > len(self.prefix):
            return self.prefixed
        return None

    def unknown(self, name: str, source: str) -> Problem:
        """The problem for an array the layout has no place for."""
        known = ", ".join(self.arrays) + (f", {self.prefix}<name>" if self.prefix else "")
        return Problem("unknown_array", f"unknown array {name!r} in {source}; {self.what} has {known}")


@dataclass(frozen=True)
class Header:
    """A member's ``.npy`` header.

    Attributes:
        shape: the declared shape (sizes as written, possibly negative or huge).
        fortran_order: whether the data is column-major.
        dtype: the declared dtype.
        data_offset: bytes from the member's start to its data.
    """

    shape: tuple[int, ...]
    fortran_order: bool
    dtype: np.dtype
    data_offset: int

    @property
    def nbytes(self) -> int:
        """Bytes of data the header declares (0 when a size is negative: that is a problem of its own)."""
        if any(d < 0 for d in self.shape):
            return 0
        return math.prod(self.shape) * self.dtype.itemsize


def read_header(stream: IO[bytes]) -> Header:
    """The header at the start of ``stream`` (format versions 1.0 and 2.0), reading no data.

    Raises:
        ValueError: no ``.npy`` magic, another format version, or a malformed header (one line).
    """
    bounded = _BoundedReader(stream, _MAX_HEADER_BYTES)
    try:
        version = np.lib.format.read_magic(bounded)
        if version == (1, 0):
            shape, fortran_order, dtype = np.lib.format.read_array_header_1_0(bounded)
        elif version == (2, 0):
            shape, fortran_order, dtype = np.lib.format.read_array_header_2_0(bounded)
        else:
            raise ValueError(f"npy format version {version[0]}.{version[1]} is not read (1.0 and 2.0 are)")
    except _HEADER_ERRORS as error:
        raise ValueError(" ".join(str(error).split())[:200]) from None
    return Header(tuple(shape), bool(fortran_order), dtype, bounded.position)


def header_problems(
    name: str, header: Header, spec: ArraySpec, max_n: int, cap_text: str, source: str
) -> list[Problem]:
    """Every problem of one member's header: dtype, rank, sizes, N, K and decompressed bytes.

    Args:
        name: the array's name (the member's name without ``.npy``).
        header: its header.
        spec: what it may declare.
        max_n: the most requests (``"N"`` axes) read.
        cap_text: where ``max_n`` comes from, for messages.
        source: the file, named in every message.

    Returns:
        The problems, empty when the member may be read.
    """
    problems: list[Problem] = []
    shape, dtype = header.shape, header.dtype
    if dtype.hasobject:
        problems.append(
            Problem(
                "dtype",
                f"{name} must not be an object array (dtype=object) in {source}; save it with a plain dtype, "
                "e.g. np.asarray(values, dtype=str) for ids; object arrays are never unpickled",
            )
        )
    elif dtype.kind not in spec.kinds or dtype.fields is not None or dtype.subdtype is not None:
        problems.append(Problem("dtype", f"{name} must have {spec.expected}; got {dtype} in {source}"))
    elif dtype.kind in TEXT and dtype.itemsize > spec.max_chars * (4 if dtype.kind == "U" else 1):
        message = f"{name} must have at most {spec.max_chars} characters per string; got {dtype} in {source}"
        problems.append(Problem("size", message))
    elif dtype.kind in NUMERIC and dtype.itemsize > _NUMERIC_ITEMSIZE:
        problems.append(Problem("dtype", f"{name} must have {spec.expected}; got {dtype} in {source}"))

    if any(d < 0 for d in shape) or len(shape) != len(spec.dims):
        problems.append(Problem("shape", f"{name} must have shape {spec.shape_text}; got {shape} in {source}"))
        return problems
    for size, want in zip(shape, spec.dims):
        if want == "N" and size > max_n:
            message = (
                f"{name} declares N = {size} requests (shape {shape}) in {source}; at most {max_n} are read "
                f"({cap_text})"
            )
            problems.append(Problem("size", message))
        elif want == "K" and size > MAX_MODES:
            message = f"{name} declares K = {size} modes (shape {shape}) in {source}; at most {MAX_MODES} are allowed"
            problems.append(Problem("too_many_modes", message))
        elif isinstance(want, int) and size != want:
            message = f"{name} must have shape {spec.shape_text}; got {shape} in {source}"
            if want == HORIZON_STEPS:
                message += f" (T = {size} steps; the Shifts horizon is {HORIZON_STEPS} steps of 0.2 s)"
            problems.append(Problem("horizon" if want == HORIZON_STEPS else "shape", message))
    if not problems and header.nbytes > MAX_MEMBER_BYTES:
        message = (
            f"{name} declares {size_text(header.nbytes)} of data (shape {shape}, {dtype}) in {source}; at most "
            f"{size_text(MAX_MEMBER_BYTES)} is read per array (MAX_MEMBER_BYTES in benchmark/formats/limits.py)"
        )
        problems.append(Problem("size", message))
    return problems


def read_data(stream: IO[bytes], header: Header) -> np.ndarray:
    """The array of a member whose header passed :func:`header_problems`, read from its start.

    At most ``header.data_offset + header.nbytes`` bytes are taken from ``stream``, whatever the
    archive says the member's size is; pickled (object) data is never loaded.

    Raises:
        ValueError: the data ends early or does not match its header.
    """
    bounded = _BoundedReader(stream, header.data_offset + header.nbytes)
    return np.lib.format.read_array(bounded, allow_pickle=False)


class _BoundedReader(io.RawIOBase):
    """A read-only view of a stream that ends after ``limit`` bytes (so no more is decompressed) and
    counts the bytes taken (``position``)."""

    def __init__(self, stream: IO[bytes], limit: int) -> None:
        super().__init__()
        self._stream = stream
        self._limit = limit
        self.position = 0

    def readable(self) -> bool:
        return True

    def read(self, size: int | None = -1) -> bytes:
        left = self._limit - self.position
        data = self._stream.read(left if size is None or size < 0 else min(size, left))
        self.position += len(data)
        return data
