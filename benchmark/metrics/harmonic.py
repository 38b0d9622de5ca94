"""The F-beta AUC of requests repeated by multiplicities, from its runs of acceptable positions.

The identity (derived in :mod:`benchmark.metrics.multiplicity`): with M copies, T of them acceptable,
K = b^2 T, and P_j the copies at least as uncertain as position j (positions by descending U),

    sum_{r=1..M} TP_r / (K + r) = T + T H(K + M) - sum_runs (G(K + M - P_{s-1}) - G(K + M - P_e)),

over the maximal runs s .. e of consecutive acceptable positions, with H the harmonic numbers and
``G(n) = n H(n)``. Each difference in the sum is of two nearby entries of a table of G kept in two
float64 parts, so it keeps full precision; the runs are then summed pairwise.
"""

from __future__ import annotations

import numpy as np

from benchmark.metrics._workspace import Workspace


class NTimesHarmonic:
    """``G(n) = n H(n)``, ``H(n) = sum_{j=1..n} 1/j``, as float64 pairs ``hi + lo`` for n = 0 .. size - 1
    (stored as the real and imaginary parts of one complex128).

    H is summed in ``numpy.longdouble`` (80-bit extended on x86-64): the error of ``G(b) - G(a)`` then
    comes from about b - a additions only. Grown on demand; an entry's value does not depend on the
    table's size, so results do not depend on the order in which batches were scored.
    """

    def __init__(self, size: int) -> None:
        self.parts = self._build(size)

    @staticmethod
    def _build(size: int) -> np.ndarray:
        harmonic = np.zeros(size, dtype=np.longdouble)
        np.cumsum(1.0 / np.arange(1, size, dtype=np.longdouble), out=harmonic[1:])
        exact = harmonic * np.arange(size, dtype=np.longdouble)
        hi = exact.astype(np.float64)
        return hi + 1j * (exact - hi).astype(np.float64)  # one gather reads both parts

    def at_least(self, size: int) -> np.ndarray:
        """(>= size,) complex128: G(n) = real + imag (hi + lo)."""
        parts = self.parts
        if parts.shape[0] < size:
            parts = self._build(max(size, parts.shape[0] * 3 // 2))
            self.parts = parts
        return parts


def f_auc_of_runs(table: NTimesHarmonic, beta2: int, probe_p: np.ndarray, before: np.ndarray, last: np.ndarray,
                  copies: np.ndarray, ws: Workspace) -> np.ndarray:
    """(B,) F-beta AUC ``(sum_{r=1..M} F_r - F_M / 2) / (M + 1)``, ``F_r = (1 + b^2) TP_r / (b^2 T + r)``.

    Args:
        table: the table of G, grown here when too short.
        beta2: b^2, an integer.
        probe_p: (p, B) int P at some positions, B count vectors.
        before: (r,) rows of ``probe_p`` holding P_{s-1}, the copies before each run of acceptable positions.
        last: (r,) rows of ``probe_p`` holding P_e, the copies up to each run's last position.
        copies: (B,) int64 M.
        ws: scratch memory.

    Returns:
        NaN where no copy is acceptable (T = 0).
    """
    shape = (before.shape[0], probe_p.shape[1])  # (r, B)
    upper = np.take(probe_p, before, axis=0, out=ws.array("upper", shape, probe_p.dtype), mode="clip")  # P_{s-1}
    lower = np.take(probe_p, last, axis=0, out=ws.array("lower", shape, probe_p.dtype), mode="clip")  # P_e
    rise_p = np.subtract(lower, upper, out=ws.array("rise_p", shape, probe_p.dtype))  # copies in each run
    t = np.einsum("rb->b", rise_p).astype(np.int64)  # T (einsum: sum(axis=0) is slow on narrow arrays)
    k_plus_m = beta2 * t + copies
    g = table.at_least(int(k_plus_m.max()) + 1)
    km = k_plus_m.astype(probe_p.dtype)  # the caller's dtype holds (2 + b^2) M
    np.subtract(km, upper, out=upper)  # K + M - P_{s-1}
    np.subtract(km, lower, out=lower)  # K + M - P_e
    rise = np.take(g, upper, out=ws.array("g_upper", shape, np.complex128), mode="clip")
    rise -= np.take(g, lower, out=ws.array("g_lower", shape, np.complex128), mode="clip")
    drop = _pairwise_rows(rise)  # sum over the runs of G(K + M - P_{s-1}) - G(K + M - P_e), as hi + i lo
    ends = np.maximum(k_plus_m, 1)
    at_end = g[k_plus_m]  # G(K + M)
    with np.errstate(invalid="ignore", divide="ignore"):
        total = (t - (drop.real + drop.imag)) + t * (at_end.real + at_end.imag) / ends  # sum_r TP_r / (K + r)
        scale = 1.0 + beta2
        last_f = scale * t / ends  # F_M
        return np.where(t > 0, (scale * total - last_f / 2.0) / (copies + 1.0), np.nan)


def _pairwise_rows(x: np.ndarray) -> np.ndarray:
    """The sum over axis 0 of (r, B) ``x`` by pairwise halving (error ~ log2(r) ulp); ``x`` is overwritten."""
    size = x.shape[0]
    if size == 0:
        return np.zeros(x.shape[1:], dtype=x.dtype)
    while size > 1:
        half = size // 2
        x[:half] += x[size - half:size]  # an odd middle row stays for the next round
        size -= half
    return x[0].copy()
