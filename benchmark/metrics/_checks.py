"""Shape checks shared by the metric functions.

Metric inputs come from a validated :class:`~benchmark.formats.types.Submission`, so values are trusted
(finite, weights summing to one); only shapes and the few facts a wrong shape would hide are checked here,
cheaply, so that a misuse fails with a message instead of a broadcast.
"""

from __future__ import annotations

import numpy as np

from benchmark.errors import BenchmarkError


class MetricInputError(BenchmarkError, ValueError):
    """An array handed to a metric function has the wrong shape, length or kind of values."""


def shape_str(shape: tuple[int, ...]) -> str:
    """``(3, 5)`` for a shape tuple (a 1-tuple is written ``(3,)``)."""
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def as_vector(values: object, name: str, n: int | None = None) -> np.ndarray:
    """Returns ``values`` as a 1-D array (no copy when it already is one) of length ``n`` when given.

    Raises:
        MetricInputError: ``values`` is not one-dimensional, or its length is not ``n``.
    """
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise MetricInputError(f"{name} must be one-dimensional (N,); got shape {shape_str(arr.shape)}")
    if n is not None and arr.shape[0] != n:
        raise MetricInputError(f"{name} must have length N = {n}; got {arr.shape[0]}")
    return arr


def as_finite_vector(values: object, name: str, n: int | None = None) -> np.ndarray:
    """:func:`as_vector` as float64, also rejecting NaN and infinity (they would break sorting and ties).

    Raises:
        MetricInputError: wrong shape or length, or a non-finite value (the first few positions are named).
    """
    arr = as_vector(values, name, n).astype(np.float64, copy=False)
    bad = ~np.isfinite(arr)
    if bad.any():
        where = np.flatnonzero(bad)
        shown = ", ".join(str(i) for i in where[:5]) + (", ..." if where.size > 5 else "")
        raise MetricInputError(f"{name} must be finite; got {where.size} NaN/inf value(s) at index {shown}")
    return arr


def as_counts(values: object, name: str, n: int) -> np.ndarray:
    """Returns non-negative integer multiplicities of length ``n`` as float64 (exact below 2**53).

    Raises:
        MetricInputError: wrong shape, a negative or a non-integer count.
    """
    arr = as_vector(values, name, n)
    if arr.dtype.kind not in "iub":
        if arr.dtype.kind != "f" or not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise MetricInputError(f"{name} must hold integer multiplicities; got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if np.any(arr < 0):
        raise MetricInputError(f"{name} must be non-negative; got minimum {arr.min():g}")
    return arr
