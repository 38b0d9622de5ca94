"""The canonical byte layout of a ``Trajectory.points`` entry, shared by the reader's fast path and the writer.

A point with x and y set and z omitted is 20 bytes: the field key ``0x0A``, the length 18, then
``0x09`` and 8 bytes of x, ``0x11`` and 8 bytes of y. A trajectory of T such points is one block of
``T * 20`` bytes, which both sides copy whole instead of point by point.
"""

from __future__ import annotations

import numpy as np

CANONICAL_POINT = 20  # bytes of a points entry with x and y set: key, length 18, 0x09 + 8, 0x11 + 8
POINT = np.dtype(  # that entry as a packed record (the doubles are unaligned)
    {
        "names": ["key", "size", "x_key", "x", "y_key", "y"],
        "formats": ["u1", "u1", "u1", "<f8", "u1", "<f8"],
        "offsets": [0, 1, 2, 3, 11, 12],
        "itemsize": CANONICAL_POINT,
    }
)


def windows(buf: np.ndarray, width: int) -> np.ndarray:
    """(B - width + 1, width) view whose row i is ``buf[i:i + width]``, writeable when ``buf`` is."""
    rows = max(buf.shape[0] - width + 1, 0)
    return np.lib.stride_tricks.as_strided(buf, shape=(rows, width), strides=(1, 1), writeable=buf.flags.writeable)
