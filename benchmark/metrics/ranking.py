"""One sort of the uncertainty U, with its ties, shared by retention curves, F-beta and OOD ROC-AUC."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.metrics._checks import as_finite_vector


@dataclass(frozen=True, eq=False)
class UncertaintyOrder:
    """One ascending sort of U with its groups of exactly equal values; build with :func:`sort_uncertainty`.

    Attributes:
        order: (N,) int64, stable ascending argsort of U (most certain first).
        group_starts: (G,) int64, position in sorted order where each run of equal U starts.
        group_sizes: (G,) int64, requests in each run.
        group_of_sorted: (N,) int64, run index of each sorted position.
        rank_weight: (N,) float64 in input order, ``N + 1 - r`` with r the request's 1-based ascending
            rank averaged over its tie group: the number of curve points that count the request.
    """

    order: np.ndarray
    group_starts: np.ndarray
    group_sizes: np.ndarray
    group_of_sorted: np.ndarray
    rank_weight: np.ndarray

    @property
    def n(self) -> int:
        """Number of requests N."""
        return int(self.order.shape[0])

    @property
    def has_ties(self) -> bool:
        """True when two requests share a U value."""
        return self.group_starts.shape[0] < self.n

    def average_ranks(self) -> np.ndarray:
        """(N,) float64 1-based ascending ranks of U in input order, ties given their average rank."""
        return (self.n + 1.0) - self.rank_weight


def sort_uncertainty(uncertainty: np.ndarray) -> UncertaintyOrder:
    """Sorts U once for every retention computation that shares it.

    Args:
        uncertainty: (N,) finite values, higher = less certain. Values tie only when exactly equal
            (``-0.0 == 0.0``).

    Raises:
        MetricInputError: not one-dimensional or not finite.
    """
    u = as_finite_vector(uncertainty, "uncertainty")
    n = u.shape[0]
    order = np.argsort(u, kind="stable")
    u_sorted = u[order]
    starts_mask = np.ones(n, dtype=bool)
    np.not_equal(u_sorted[1:], u_sorted[:-1], out=starts_mask[1:])
    starts = np.flatnonzero(starts_mask)
    sizes = np.diff(np.append(starts, n))
    group_of_sorted = np.cumsum(starts_mask) - 1
    average_rank = starts + (sizes + 1) / 2.0
    rank_weight = np.empty(n)
    rank_weight[order] = (n + 1.0) - average_rank[group_of_sorted]
    arrays = (order, starts, sizes, group_of_sorted, rank_weight)
    for arr in arrays:
        arr.flags.writeable = False
    return UncertaintyOrder(*arrays)
