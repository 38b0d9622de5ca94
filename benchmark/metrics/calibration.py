"""Calibration of mode confidences and of the uncertainty U (extensions; ``docs/metrics.md``, "Calibration").

A request's *hit* is its mode of least ADE (the lowest index on a tie); every valid mode's weight is read
as the forecast probability that it is the hit. The reliability of those forecasts is measured by the
expected calibration error over equal-mass confidence bins (:func:`reliability`) and, per request, by the
multi-class Brier score (computed with the other per-request metrics). U is judged by its Spearman rank
correlation with a per-request error (:func:`spearman`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from benchmark.metrics._checks import MetricInputError
from benchmark.metrics.ranking import UncertaintyOrder, sort_uncertainty

ECE_BINS = 15  # as in Guo et al. (2017); bins of equal mass as in Nixon et al. (2019)


@dataclass(frozen=True)
class Reliability:
    """The reliability diagram of a set of confidence forecasts and its expected calibration error.

    Attributes:
        ece: ``sum_b (n_b / M) |confidence_b - frequency_b|``, in [0, 1]; lower is better; NaN without samples.
        confidence: (B,) mean confidence of each non-empty bin, ascending.
        frequency: (B,) share of the bin's forecasts that came true (the mode was the hit).
        count: (B,) forecasts in each bin.
    """

    ece: float
    confidence: np.ndarray
    frequency: np.ndarray
    count: np.ndarray


def reliability(confidence: np.ndarray, outcome: np.ndarray, n_bins: int = ECE_BINS, *,
                descending: bool = False) -> Reliability:
    """Equal-mass reliability bins and the expected calibration error of forecasts ``confidence``.

    Sorted ascending, the forecasts are cut into ``n_bins`` runs of equal count; a run boundary that falls
    inside a run of equal confidences moves to that run's start, so equal forecasts always share a bin
    (bins are then only as equal as the ties allow) and nothing depends on the input order. Empty bins
    are dropped.

    Args:
        confidence: (M,) forecast probabilities. outcome: (M,) bool, whether each came true.
        n_bins: bins before ties merge any, >= 1.
        descending: ``confidence`` is already sorted non-increasing (as a
            :class:`~benchmark.metrics.mode_samples.RankedModes` holds it): no sort is needed.

    Raises:
        MetricInputError: the lengths differ or ``n_bins`` < 1.
    """
    c = np.asarray(confidence, dtype=np.float64)
    hit = np.asarray(outcome, dtype=bool)
    if c.shape != hit.shape or c.ndim != 1:
        raise MetricInputError(f"confidence and outcome must be (M,) of one length; got {c.shape} and {hit.shape}")
    if int(n_bins) != n_bins or n_bins < 1:
        raise MetricInputError(f"n_bins must be a positive integer; got {n_bins!r}")
    m = c.shape[0]
    if m == 0:
        empty = np.zeros(0)
        return Reliability(math.nan, empty, empty, np.zeros(0, dtype=np.int64))
    if descending:
        c, hit = c[::-1], hit[::-1]
    else:
        order = np.argsort(c)
        c, hit = c[order], hit[order]
    edges = c[(np.arange(1, n_bins) * m) // n_bins]
    starts = np.unique(np.concatenate([[0], np.searchsorted(c, edges, side="left")]))
    starts = starts[starts < m]
    count = np.diff(np.append(starts, m))
    mean_confidence = np.add.reduceat(c, starts) / count
    frequency = np.add.reduceat(hit.astype(np.float64), starts) / count
    ece = float(np.sum(count * np.abs(mean_confidence - frequency)) / m)
    return Reliability(ece, mean_confidence, frequency, count)


def spearman(x: np.ndarray, y: np.ndarray, *, x_order: UncertaintyOrder | None = None,
             y_order: UncertaintyOrder | None = None) -> float:
    """Spearman's rank correlation of ``x`` and ``y``: Pearson's correlation of their average ranks
    (ties share their mean rank), the value of ``scipy.stats.spearmanr``. NaN when either is constant.

    Args:
        x, y: (N,) finite values (U and a per-request error). x_order, y_order: precomputed sorts of them.
    """
    rx = (x_order if x_order is not None else sort_uncertainty(x)).average_ranks()
    ry = (y_order if y_order is not None else sort_uncertainty(y)).average_ranks()
    if rx.shape != ry.shape:
        raise MetricInputError(f"x and y must have the same length; got {rx.shape[0]} and {ry.shape[0]}")
    dx, dy = rx - rx.mean(), ry - ry.mean()
    # NumPy's own loops, not BLAS: its threaded dot products slow down badly on a loaded machine
    sxx, syy, sxy = (float(np.einsum("i,i->", a, b)) for a, b in ((dx, dx), (dy, dy), (dx, dy)))
    denominator = math.sqrt(sxx * syy)
    return sxy / denominator if denominator > 0 else math.nan
