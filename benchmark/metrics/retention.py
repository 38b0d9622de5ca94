"""Retention curves and R-AUC: how well the uncertainty U ranks the errors (``docs/metrics.md``, "Retention").

The Shifts convention (devkit ``sdc/assessment.py``, ``calc_uncertainty_regection_curve``), for one
per-request error e (lower is better) and the submitted U (higher = less certain):

1. Tie grouping: e[i] is replaced by the mean of e over every request whose U equals U[i] exactly, so the
   result does not depend on the input order.
2. Requests are ordered by ascending U (most certain first).
3. Point j of the N + 1 point curve (j = 0 .. N requests rejected, most uncertain first) is
   ``(sum of the grouped errors of the N - j most certain requests) / N``: rejected requests count as
   error 0 (an oracle) and the denominator stays N. Point 0 is mean(e), point N is 0.
4. R-AUC is the plain mean of the N + 1 points. Lower is better.

Closed form used here: with 1-based ascending ranks r and a tie group's ranks replaced by their average,
``R-AUC = sum_i e_i (N + 1 - r_i) / (N (N + 1))``; it equals the mean of the curve exactly in exact
arithmetic (each request is counted by N + 1 - r points) and to about 1e-15 relative in floating point.
The same form with multiplicities c_i (M = sum c) scores a bootstrap resample without duplicating it:
a tie group g holding C_g copies after S_{g-1} earlier copies has average rank S_{g-1} + (C_g + 1) / 2
(:mod:`benchmark.metrics.multiplicity`).

Sorting U once (:func:`sort_uncertainty`) serves every metric, since they all share U.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from benchmark.metrics._checks import MetricInputError, as_counts, as_finite_vector
from benchmark.metrics.fbeta import FBetaResult, f_beta_retention
from benchmark.metrics.multiplicity import counts_layout, score_counts
from benchmark.metrics.ranking import UncertaintyOrder, sort_uncertainty

__all__ = [
    "FBetaResult",
    "UncertaintyOrder",
    "f_beta_retention",
    "prediction_rejection_ratio",
    "prr_of",
    "r_auc",
    "r_auc_many",
    "r_auc_optimal",
    "r_auc_random",
    "r_auc_weighted",
    "retention_curve",
    "row_dots",
    "sort_uncertainty",
]


def row_dots(matrix: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """``matrix @ vector`` for (m, N) and (N,) (or ``vector @ vector`` for two (N,)) without BLAS.

    NumPy's own loop is used on purpose: OpenBLAS's threaded products slow down by an order of magnitude
    when other processes hold the cores, and its results may depend on the thread count.
    """
    return np.einsum("...n,n->...", matrix, vector)


def _order_for(uncertainty: np.ndarray | None, order: UncertaintyOrder | None, n: int) -> UncertaintyOrder:
    if order is None:
        if uncertainty is None:
            raise MetricInputError("pass either uncertainty or a precomputed order")
        order = sort_uncertainty(uncertainty)
    if order.n != n:
        raise MetricInputError(f"errors and uncertainty must have the same length N; got {n} and {order.n}")
    return order


def retention_curve(
    errors: np.ndarray, uncertainty: np.ndarray | None = None, *, order: UncertaintyOrder | None = None
) -> np.ndarray:
    """The Shifts retention curve of ``errors`` ranked by ``uncertainty`` (module docstring, steps 1-3).

    Args:
        errors: (N,) finite per-request errors, lower is better (e.g. cnll, min_ade).
        uncertainty: (N,) finite U, higher = less certain; or pass ``order`` from :func:`sort_uncertainty`.
        order: a precomputed sort of U, reused across error arrays.

    Returns:
        (N + 1,) float64: point j is the error with the j most uncertain requests rejected; point 0 is the
        mean error, point N is 0. ``[nan]`` when N = 0.
    """
    e = as_finite_vector(errors, "errors")
    o = _order_for(uncertainty, order, e.shape[0])
    n = o.n
    if n == 0:
        return np.array([np.nan])
    grouped = e[o.order]
    if o.has_ties:
        means = np.add.reduceat(grouped, o.group_starts) / o.group_sizes
        grouped = means[o.group_of_sorted]
    curve = np.empty(n + 1)
    curve[:n] = np.cumsum(grouped)[::-1] / n
    curve[n] = 0.0
    return curve


def r_auc(
    errors: np.ndarray, uncertainty: np.ndarray | None = None, *, order: UncertaintyOrder | None = None
) -> float:
    """Area under the retention curve: the mean of its N + 1 points. Lower is better.

    Args:
        errors: (N,) finite per-request errors.
        uncertainty: (N,) finite U; or pass ``order``.
        order: a precomputed sort of U.

    Returns:
        R-AUC in the unit of ``errors``; NaN when N = 0. Ties in U are grouped (module docstring).
    """
    e = as_finite_vector(errors, "errors")
    o = _order_for(uncertainty, order, e.shape[0])
    if o.n == 0:
        return float("nan")
    return float(row_dots(e, o.rank_weight)) / (o.n * (o.n + 1.0))


def r_auc_many(
    errors: Mapping[str, np.ndarray] | np.ndarray,
    uncertainty: np.ndarray | None = None,
    *,
    order: UncertaintyOrder | None = None,
) -> dict[str, float] | np.ndarray:
    """R-AUC of several error arrays that share one U, sorting U once.

    Args:
        errors: a mapping of name to (N,) errors, or an (M, N) array.
        uncertainty: (N,) finite U; or pass ``order``.
        order: a precomputed sort of U.

    Returns:
        ``{name: R-AUC}`` for a mapping, an (M,) float64 array for an array; each equal to :func:`r_auc`.
    """
    if isinstance(errors, Mapping):
        items = {name: as_finite_vector(e, f"errors[{name!r}]") for name, e in errors.items()}
        n = next(iter(items.values())).shape[0] if items else (order.n if order is not None else 0)
        o = _order_for(uncertainty, order, n)
        for name, e in items.items():
            if e.shape[0] != o.n:
                raise MetricInputError(f"errors[{name!r}] must have length N = {o.n}; got {e.shape[0]}")
        scale = o.n * (o.n + 1.0)
        if o.n == 0:
            return {name: float("nan") for name in items}
        return {name: float(row_dots(e, o.rank_weight)) / scale for name, e in items.items()}
    matrix = np.asarray(errors, dtype=np.float64)
    if matrix.ndim != 2:
        raise MetricInputError(f"errors must be a mapping or an (M, N) array; got {matrix.ndim} dimension(s)")
    if not np.all(np.isfinite(matrix)):
        raise MetricInputError("errors must be finite")
    o = _order_for(uncertainty, order, matrix.shape[1])
    if o.n == 0:
        return np.full(matrix.shape[0], np.nan)
    return row_dots(matrix, o.rank_weight) / (o.n * (o.n + 1.0))


def r_auc_random(errors: np.ndarray) -> float:
    """R-AUC of an uninformative U, analytically ``mean(errors) / 2`` (the expected curve is a line)."""
    e = as_finite_vector(errors, "errors")
    return float(np.mean(e)) / 2.0 if e.size else float("nan")


def r_auc_optimal(errors: np.ndarray) -> float:
    """R-AUC of the ideal U, the curve with U := errors (the largest errors rejected first)."""
    return r_auc(errors, errors)


def prediction_rejection_ratio(
    errors: np.ndarray, uncertainty: np.ndarray | None = None, *, order: UncertaintyOrder | None = None
) -> float:
    """PRR = 100 (R-AUC - random) / (optimal - random), in percent; higher is better.

    100 for an optimal U, about 0 for an uninformative one, negative when U ranks errors backwards.
    NaN when optimal equals random (e.g. all errors equal) or N = 0.
    """
    rand = r_auc_random(errors)
    optimal = r_auc_optimal(errors)
    if not optimal - rand:
        return float("nan")
    return prr_of(r_auc(errors, uncertainty, order=order), rand, optimal)


def prr_of(r_auc_value: float, random: float, optimal: float) -> float:
    """PRR from the three R-AUCs already at hand: ``100 (R-AUC - random) / (optimal - random)``, NaN if
    optimal equals random (as :func:`prediction_rejection_ratio`, which computes all three)."""
    denominator = optimal - random
    if not denominator:
        return float("nan")
    return 100.0 * (r_auc_value - random) / denominator


def r_auc_weighted(
    errors: np.ndarray,
    uncertainty: np.ndarray | None,
    counts: np.ndarray,
    *,
    order: UncertaintyOrder | None = None,
) -> float:
    """R-AUC of the requests repeated ``counts[i]`` times each, without building the repeated arrays.

    Equal to ``r_auc(np.repeat(errors, counts), np.repeat(uncertainty, counts))`` (copies of a request
    share its U and so join its tie group); see :mod:`benchmark.metrics.multiplicity` for the closed
    form, which also scores scene-bootstrap resamples.

    Args:
        errors: (N,) finite per-request errors.
        uncertainty: (N,) finite U; or None with ``order``.
        counts: (N,) non-negative integer multiplicities.
        order: a precomputed sort of U.

    Returns:
        R-AUC; NaN when every count is 0.
    """
    e = as_finite_vector(errors, "errors")
    o = _order_for(uncertainty, order, e.shape[0])
    c = as_counts(counts, "counts", o.n)
    if o.n == 0:
        return float("nan")
    u = as_finite_vector(uncertainty, "uncertainty") if uncertainty is not None else _group_values(o)
    layout = counts_layout(u, np.arange(o.n), o.n, errors=[e])
    return float(score_counts(layout, c.astype(np.int64)).r_auc[0])


def _group_values(order: UncertaintyOrder) -> np.ndarray:
    """(N,) a stand-in for U with the same order and ties: each request's ascending tie-group index."""
    values = np.empty(order.n)
    values[order.order] = order.group_of_sorted
    return values
