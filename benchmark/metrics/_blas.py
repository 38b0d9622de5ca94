"""Matrix products in BLAS calls small enough to run on the calling thread.

OpenBLAS computes a product of a few hundred thousand multiply-adds on the calling thread; a larger one
wakes its worker threads, which keep spinning on the other cores for a while after the call returns.
The bootstrap makes many such products one after the other, so it keeps every call small: many small
calls cost far less than the spinning (on a busy machine a threaded call can also wait for a core).
"""

from __future__ import annotations

import numpy as np

_MOST_PRODUCTS = 1 << 16  # multiply-adds of one BLAS call: OpenBLAS 0.3 threads gemv from about 2**19


def add_product(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out += a @ b`` for float64 (m, k) ``a`` and (k, n) ``b``, the k axis cut into chunks.

    Each chunk has at most ``_MOST_PRODUCTS`` multiply-adds (or one column of ``a``), so its call stays
    on this thread, and the chunks are added to ``out`` in order: the result does not depend on how many
    cores the machine has.
    """
    m, k = a.shape
    n = b.shape[1]
    step = max(1, _MOST_PRODUCTS // max(m * n, 1))
    for first in range(0, k, step):
        out += a[:, first:first + step] @ b[first:first + step]
    return out
