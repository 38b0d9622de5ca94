"""The energy score of the weighted modes, a proper scoring rule (an extension; ``docs/metrics.md``).

With the prediction read as the discrete distribution that puts weight w_k on mode x_k (the T x 2
positions flattened to one vector), the energy score of Gneiting and Raftery (2007, eq. 22, beta = 1) is

    ES = E||X - y|| - 1/2 E||X - X'|| = sum_k w_k ||x_k - y|| - sum_{a < b} w_a w_b ||x_a - x_b||

with X, X' independent draws and y the ground truth: exact from the K modes, no sampling. Metres; lower
is better; 0 for all weight on a mode equal to the ground truth. :func:`per_request_metrics` computes the
first sum with the other distances; this module gives the second, the spread of the modes.
"""

from __future__ import annotations

import numpy as np

_BLOCK = 512  # requests per block: the pairwise differences of a block stay in cache


def mode_spread(trajectories: np.ndarray, weights: np.ndarray, invalid: np.ndarray | None = None) -> np.ndarray:
    """``sum_{a < b} w_a w_b ||x_a - x_b||`` per request, the norm over the flattened T x 2 positions.

    Args:
        trajectories: (c, K, T, 2) predicted positions, metres (float32 or float64).
        weights: (c, K) mode weights.
        invalid: (c, K) bool, True for padded modes: they take no part (their contents are never read
            into a sum). None: all modes are real.

    Returns:
        (c,) float64, metres. Each request's sums run over its own modes only, so the result does not
        depend on how requests are chunked.
    """
    c, k = trajectories.shape[:2]
    out = np.zeros(c)
    w = np.array(weights, dtype=np.float64)
    if invalid is not None:
        w[invalid] = 0.0
    for a in range(0, c, _BLOCK):
        b = min(c, a + _BLOCK)
        x = trajectories[a:b].reshape(b - a, k, -1).astype(np.float64)  # (b, K, 2T)
        if invalid is not None:
            x[invalid[a:b]] = 0.0
        out[a:b] = spread_of_block(x, w[a:b])
    return out


def spread_of_block(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """:func:`mode_spread` of a block: ``x`` (b, K, D) float64 positions, or positions less one vector per
    request (the differences are the same), ``w`` (b, K) weights with 0 on padded modes. Returns (b,)."""
    total = np.zeros(x.shape[0])
    for first in range(x.shape[1] - 1):
        diff = x[:, first + 1 :] - x[:, first, None]  # (b, K - first - 1, D)
        distance = np.sqrt(np.einsum("bpt,bpt->bp", diff, diff))  # one dot product per pair
        total += w[:, first] * np.einsum("bp,bp->b", distance, w[:, first + 1 :])
    return total
