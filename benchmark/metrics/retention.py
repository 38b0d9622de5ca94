"""Retention curves and R-AUC: how well the uncertainty U ranks the errors (METRICS.md, "Retention").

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
a tie group g holding C_g copies after S_{g-1} earlier copies has average rank S_{g-1} + (C_g + 1) / 2.

Sorting U once (:func:`sort_uncertainty`) serves every metric, since they all share U.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from benchmark.metrics._checks import MetricInputError, as_counts, as_finite_vector
from benchmark.metrics.fbeta import FBetaResult, f_beta_retention
from benchmark.metrics.ranking import UncertaintyOrder, sort_uncertainty

__all__ = [
    "FBetaResult",
    "UncertaintyOrder",
    "f_beta_retention",
    "prediction_rejection_ratio",
    "r_auc",
    "r_auc_many",
    "r_auc_optimal",
    "r_auc_random",
    "r_auc_weighted",
    "retention_curve",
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


def r_auc(errors: np.ndarray, uncertainty: np.ndarray | None = None, *, order: UncertaintyOrder | None = None) -> float:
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
        return {name: (float(row_dots(e, o.rank_weight)) / scale if o.n else float("nan")) for name, e in items.items()}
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
    denominator = r_auc_optimal(errors) - rand
    if not denominator:
        return float("nan")
    return 100.0 * (r_auc(errors, uncertainty, order=order) - rand) / denominator


_LANES = 8192  # sorted positions advanced together by one step of the prefix-sum loop


@dataclass(frozen=True, eq=False)
class CountsLayout:
    """Errors sorted by U, arranged to score many multiplicity vectors fast (one per bootstrap resample).

    Sorted position ``i`` sits at cell ``(i % P, i // P)`` of a (P, L) grid: each column is a run of P
    consecutive positions, so the running count over all N positions is one vectorised add per row plus a
    per-column offset, instead of a slow sequential ``np.cumsum``. Padding cells point at an extra
    count-table entry that is always 0. Build with :func:`counts_layout`.

    Attributes:
        order: the sort of U.
        table_index: (P, L) intp, for each cell the entry of the count table giving its multiplicity.
        errors: (m, P, L) float64 errors of the sorted requests (0 in padding).
        table_size: number of entries of the count table (e.g. scenes).
        start_cells, end_cells: (G,) flat cells of the first and last position of each tie group
            (None without ties).
        group_of_cell: (P, L) tie group of each cell (None without ties).
    """

    order: UncertaintyOrder
    table_index: np.ndarray
    errors: np.ndarray
    table_size: int
    start_cells: np.ndarray | None
    end_cells: np.ndarray | None
    group_of_cell: np.ndarray | None


def counts_layout(
    order: UncertaintyOrder, errors: Sequence[np.ndarray], table_index: np.ndarray, table_size: int
) -> CountsLayout:
    """Prepares :func:`r_auc_of_counts` for one U, several error arrays and a count table.

    Args:
        order: the sort of U (N requests).
        errors: (N,) finite error arrays in input order.
        table_index: (N,) int in [0, table_size), the count-table entry of each request (its scene for a
            scene bootstrap, itself for per-request counts).
        table_size: number of count-table entries.
    """
    n = order.n
    rows = max(1, -(-n // _LANES))
    lanes = max(1, -(-n // rows))
    pad = rows * lanes - n

    def grid(sorted_values: np.ndarray, fill: float | int) -> np.ndarray:
        padded = np.concatenate([sorted_values, np.full(pad, fill, dtype=sorted_values.dtype)])
        return np.ascontiguousarray(padded.reshape(lanes, rows).T)

    cells = grid(np.arange(n), -1).ravel()  # sorted position held by each cell, -1 for padding
    cell_of_position = np.empty(n, dtype=np.intp)
    cell_of_position[cells[cells >= 0]] = np.flatnonzero(cells >= 0)
    ties = order.has_ties
    return CountsLayout(
        order=order,
        table_index=grid(np.asarray(table_index, dtype=np.intp)[order.order], table_size),
        errors=np.stack([grid(np.asarray(e, dtype=np.float64)[order.order], 0.0) for e in errors]),
        table_size=int(table_size),
        start_cells=cell_of_position[order.group_starts] if ties else None,
        end_cells=cell_of_position[order.group_starts + order.group_sizes - 1] if ties else None,
        group_of_cell=grid(order.group_of_sorted, 0) if ties else None,
    )


def r_auc_of_counts(
    layout: CountsLayout,
    table_counts: np.ndarray,
    *,
    sum_ec: np.ndarray | None = None,
    sum_ec2: np.ndarray | None = None,
) -> np.ndarray:
    """R-AUC of every error array of ``layout`` with request i repeated ``table_counts[table_index[i]]`` times.

    With S_i the copies at sorted positions up to and including i, M = S_N, and a tie group g holding
    C_g copies that ends at S = S_g, the copies' average rank is ``r_g = S_g - (C_g - 1) / 2``, so

        M (M + 1) R-AUC = sum_i e_i c_i (M + 1 - r_g(i))
                        = (M + 1/2) sum_i e_i c_i - 1/2 sum_i e_i c_i (2 S_g(i) - C_g(i)),

    which without ties is ``(M + 1/2) sum e c - sum e c S + 1/2 sum e c^2``.

    Args:
        layout: from :func:`counts_layout`.
        table_counts: (table_size,) non-negative integer counts, as float64.
        sum_ec, sum_ec2: optional (m,) ``sum_i e_i c_i`` and ``sum_i e_i c_i^2`` when the caller has them
            cheaper (the bootstrap gets them per scene); computed here otherwise.

    Returns:
        (m,) float64 R-AUC; NaN where every count is 0.
    """
    table = np.append(table_counts, 0.0)
    c = table[layout.table_index]  # (P, L) multiplicity of each sorted position
    column_totals = c.sum(axis=0)
    m = float(column_totals.sum())
    if m == 0:
        return np.full(layout.errors.shape[0], np.nan)
    s = np.empty_like(c)
    offsets = np.cumsum(column_totals)
    offsets -= column_totals
    np.add(offsets, c[0], out=s[0])
    for p in range(1, c.shape[0]):
        np.add(s[p - 1], c[p], out=s[p])  # s: copies up to and including each position
    if layout.group_of_cell is not None:
        flat_s, flat_c = s.ravel(), c.ravel()
        # 2 S_g - C_g = S at the group's end + S just before its start
        v = flat_s[layout.end_cells] + (flat_s[layout.start_cells] - flat_c[layout.start_cells])
        v_cells = v[layout.group_of_cell]
    out = np.empty(layout.errors.shape[0])
    for k, e in enumerate(layout.errors):
        ec = np.einsum("pl,pl->", e, c) if sum_ec is None else sum_ec[k]
        if layout.group_of_cell is not None:
            half_ecv = 0.5 * np.einsum("pl,pl,pl->", e, c, v_cells)
        else:
            ec2 = np.einsum("pl,pl,pl->", e, c, c) if sum_ec2 is None else sum_ec2[k]
            half_ecv = np.einsum("pl,pl,pl->", e, c, s) - 0.5 * ec2
        out[k] = ((m + 0.5) * ec - half_ecv) / (m * (m + 1.0))
    return out


def r_auc_weighted(
    errors: np.ndarray,
    uncertainty: np.ndarray | None,
    counts: np.ndarray,
    *,
    order: UncertaintyOrder | None = None,
) -> float:
    """R-AUC of the requests repeated ``counts[i]`` times each, without building the repeated arrays.

    Equal to ``r_auc(np.repeat(errors, counts), np.repeat(uncertainty, counts))`` (copies of a request
    share its U and so join its tie group); see :func:`r_auc_of_counts` for the closed form. This is how
    a scene bootstrap resample is scored.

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
    return float(r_auc_of_counts(counts_layout(o, [e], np.arange(o.n), o.n), c)[0])
