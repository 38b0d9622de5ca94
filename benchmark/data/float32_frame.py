"""The official renderer's float32 arithmetic: global points to pixels, global vectors to the agent frame.

The Shifts renderer (``ysdc_dataset_api``, ``features/rendering.py`` and ``utils/transform.py``) works in
float32, and its rasters carry that rounding: velocities are multiples of the float32 spacing at the
magnitude of the frame's translation (1/2048 m/s at 4096..8192 m), and a box corner near a pixel edge
lands on the side the float32 value says. This module repeats each of its roundings:

- frame: ``float32(inverse(pose))`` of the agent at (x, y) with heading h, the inverse taken in float64,
  so rows ``(cos h, sin h, -(x cos h + y sin h))`` and ``(-sin h, cos h, x sin h - y cos h)`` (the
  column of z left out), each entry rounded once to float32;
- raster: the float32 product ``[[k, 0, 0, W/2], [0, k, 0, H/2], [0, 0, 1, 0], [0, 0, 0, 1]] @ frame``,
  ``k = float32(1 / resolution)``, whose entries are ``fl(k m)`` and, for the translation,
  ``fl(fl(k m) + W/2)`` (every other product of that sum is exactly 0 or 1 times an entry). The
  official matrix adds ``rows / 2`` to x and ``cols / 2`` to y; the two agree for the square rasters of
  the paper, and here x (the column) is offset by half the width, y by half the height;
- a point (float32, rounded once from the stored float64) goes through one float32 BLAS product with
  ``(x, y, 0, 1)``. A BLAS kernel with fused multiply-add (OpenBLAS on x86-64 with FMA, and on arm64)
  accumulates it in order: ``fl(fl(fma(m01, y, fl(m00 x))) + m03)``, the 0 adding nothing;
- a vector (velocity, acceleration) is that point of the frame matrix minus its translation,
  ``fl(p - m03)``;
- a pixel is ``rint(fl(p - 0.5))``, half to even.
"""

from __future__ import annotations

import math

import numpy as np

HALF = np.float32(0.5)


def fma32(a: np.ndarray | np.float32, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``a * b + c`` of float32 values rounded once to float32, as a fused multiply-add.

    The product is exact in float64 (24 + 24 bits); the sum is rounded to odd in float64 (its exact
    rounding error, Knuth's two-sum, says which way), from which one rounding to float32 is correct
    (53 >= 2 x 24 + 2 bits; Boldo and Melquiond, "When double rounding is odd", 2005).
    """
    product = np.asarray(a, dtype=np.float64) * np.asarray(b, dtype=np.float64)
    addend = np.asarray(c, dtype=np.float64)
    total = product + addend
    back = total - product
    error = (product - (total - back)) + (addend - back)
    even = (total.view(np.uint64) & 1) == 0
    nudge = (error != 0) & even
    if nudge.any():
        total = total.copy()
        total[nudge] = np.nextafter(total[nudge], np.where(error[nudge] > 0, np.inf, -np.inf))
    return total.astype(np.float32)


def frame_matrix(position: np.ndarray, heading: float) -> np.ndarray:
    """(2, 3) float32 rows (m00, m01, m03), (m10, m11, m13) of the global-to-agent transform."""
    c, s = math.cos(heading), math.sin(heading)  # as transforms3d's euler2mat computes them
    x, y = float(position[0]), float(position[1])
    return np.array([[c, s, -(c * x + s * y)], [-s, c, s * x - c * y]]).astype(np.float32)


def raster_matrix(frame: np.ndarray, resolution_m: float, width_px: int, height_px: int) -> np.ndarray:
    """(2, 3) float32: ``frame`` followed by the scale to pixels and the shift to the raster centre."""
    k = np.float32(1.0 / resolution_m)
    out = k * frame  # float32 products
    out[:, 2] += np.array([width_px / 2, height_px / 2], dtype=np.float32)
    return out


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n, 2) float32 points through a (2, 3) float32 matrix, rounded as the official product."""
    x, y = points[:, 0], points[:, 1]
    out = np.empty(points.shape, dtype=np.float32)
    for row in range(2):
        m0, m1, m3 = matrix[row]
        out[:, row] = fma32(m1, y, m0 * x) + m3
    return out


def to_agent_vectors(frame: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """(n, 2) global vectors (any float dtype) -> (n, 2) float32 agent-frame vectors, officially rounded."""
    return transform_points(frame, np.asarray(vectors, dtype=np.float32)) - frame[:, 2]


def to_pixels(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n, 2) float32 global points -> (n, 2) int32 pixels (x = column, y = row) through a raster matrix."""
    return np.rint(transform_points(matrix, points) - HALF).astype(np.int32)
