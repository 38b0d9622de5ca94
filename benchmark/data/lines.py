"""The pixels OpenCV's 8-connected line drawing sets, for many segments at once (NumPy).

For integer end points (``shift = 0``) and thickness 1, ``cv2.line`` and ``cv2.polylines`` on a
non-8-bit image draw with ``LINE_8`` whatever line type is asked for, through a line iterator that
first clips the segment to the image and then walks it left to right with Bresenham's rule. This
module reproduces both steps in closed form, so that a raster channel made of thousands of segments
(lane direction: one value per segment) costs a few array operations instead of one OpenCV call per
segment. The tests compare it with ``cv2.line`` on many random segments.
"""

from __future__ import annotations

import numpy as np


def _code(x, y, width: int, height: int, with_y: bool = True):
    """Outcodes of clipLine: 1 left, 2 right, 4 above, 8 below."""
    c = (x < 0).astype(np.int64) + (x > width - 1) * 2
    return c + (y < 0) * 4 + (y > height - 1) * 8 if with_y else c


def _clip(x1, y1, x2, y2, c1, c2, width: int, height: int):
    """Clip segments that cross the border to [0, width-1] x [0, height-1] as OpenCV's ``clipLine``
    does (int64 arithmetic, quotients truncated towards zero, the first end point clipped first)."""
    right, bottom = width - 1, height - 1
    with np.errstate(divide="ignore", invalid="ignore"):
        m = (c1 & 12) != 0
        a = np.where(c1 < 8, 0, bottom)
        x1 = np.where(m, x1 + np.trunc((a - y1) * (x2 - x1).astype(np.float64) / (y2 - y1)).astype(np.int64), x1)
        y1 = np.where(m, a, y1)
        c1 = np.where(m, _code(x1, y1, width, height, False), c1)
        m = (c2 & 12) != 0
        a = np.where(c2 < 8, 0, bottom)
        x2 = np.where(m, x2 + np.trunc((a - y2) * (x2 - x1).astype(np.float64) / (y2 - y1)).astype(np.int64), x2)
        y2 = np.where(m, a, y2)
        c2 = np.where(m, _code(x2, y2, width, height, False), c2)
        again = ((c1 & c2) == 0) & ((c1 | c2) != 0)
        m = again & (c1 != 0)
        a = np.where(c1 == 1, 0, right)
        y1 = np.where(m, y1 + np.trunc((a - x1) * (y2 - y1).astype(np.float64) / (x2 - x1)).astype(np.int64), y1)
        x1 = np.where(m, a, x1)
        c1 = np.where(m, 0, c1)
        m = again & (c2 != 0)
        a = np.where(c2 == 1, 0, right)
        y2 = np.where(m, y2 + np.trunc((a - x2) * (y2 - y1).astype(np.float64) / (x2 - x1)).astype(np.int64), y2)
        x2 = np.where(m, a, x2)
        c2 = np.where(m, 0, c2)
    return x1, y1, x2, y2, (c1 | c2) == 0


def line8_pixels(p0: np.ndarray, p1: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels of the segments ``p0[i] -> p1[i]`` as ``cv2.line(..., thickness=1, shift=0)`` draws them.

    Args:
        p0, p1: (n, 2) integer (x = column, y = row) end points; any magnitude.
        width, height: the image size; pixels outside are never produced.

    Returns:
        (segment, x, y): three (m,) int64 arrays, one entry per drawn pixel, grouped by segment in
        segment order (a pixel where segments meet appears once per segment).
    """
    x1, y1 = p0[:, 0].astype(np.int64), p0[:, 1].astype(np.int64)
    x2, y2 = p1[:, 0].astype(np.int64), p1[:, 1].astype(np.int64)
    c1, c2 = _code(x1, y1, width, height), _code(x2, y2, width, height)
    ids = np.flatnonzero((c1 & c2) == 0)  # both ends beyond one border: nothing to draw
    x1, y1, x2, y2, c1, c2 = x1[ids], y1[ids], x2[ids], y2[ids], c1[ids], c2[ids]
    visible = np.ones(ids.shape[0], dtype=bool)
    cross = np.flatnonzero((c1 | c2) != 0)
    if cross.size:
        cx1, cy1, cx2, cy2, visible[cross] = _clip(x1[cross], y1[cross], x2[cross], y2[cross], c1[cross], c2[cross],
                                                   width, height)
        x1[cross], y1[cross], x2[cross], y2[cross] = cx1, cy1, cx2, cy2
    swap = x2 < x1  # the iterator walks left to right
    x1, x2 = np.where(swap, x2, x1), np.where(swap, x1, x2)
    y1, y2 = np.where(swap, y2, y1), np.where(swap, y1, y2)
    dx, dy = x2 - x1, y2 - y1
    sy = np.where(dy < 0, -1, 1)
    dy = np.abs(dy)
    vert = dy > dx
    major, minor = np.where(vert, dy, dx), np.where(vert, dx, dy)
    count = np.where(visible, major + 1, 0)
    local = np.repeat(np.arange(ids.shape[0]), count)
    start = np.cumsum(count) - count
    k = np.arange(local.shape[0]) - np.repeat(start, count)
    M, N = major[local], minor[local]
    # minor-axis steps after k major steps: floor((2 N k + M - 1) / (2 M)), the iterator's error rule
    steps = np.where(M > 0, (2 * N * k + M - 1) // np.maximum(2 * M, 1), 0)
    v = vert[local]
    x = x1[local] + np.where(v, steps, k)
    y = y1[local] + np.where(v, k, steps) * sy[local]
    return ids[local], x, y
