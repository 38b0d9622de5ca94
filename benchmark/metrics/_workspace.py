"""Scratch arrays reused across calls, so that hot loops do not allocate fresh large arrays."""

from __future__ import annotations

import numpy as np


class Workspace:
    """Named scratch arrays reused from one call to the next (one workspace per thread).

    A fresh multi-megabyte array costs a page fault per 4 KiB on first touch, more than the arithmetic.
    """

    def __init__(self) -> None:
        self._buffers: dict[str, np.ndarray] = {}

    def array(self, name: str, shape: tuple[int, ...], dtype: type) -> np.ndarray:
        """An uninitialised C-contiguous array of ``shape`` and ``dtype``, reusing the memory of ``name``."""
        size = int(np.prod(shape))
        buffer = self._buffers.get(name)
        if buffer is None or buffer.dtype != dtype or buffer.shape[0] < size:
            buffer = np.empty(max(size, 1), dtype=dtype)
            self._buffers[name] = buffer
        return buffer[:size].reshape(shape)
