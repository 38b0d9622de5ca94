"""Whole curves of the uncertainty's quality, for figures: retention curves with their references, and the
share of shifted requests among those retained (``docs/metrics.md``, "Retention curve and R-AUC")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.metrics._checks import as_finite_vector, as_vector
from benchmark.metrics.ranking import UncertaintyOrder, sort_uncertainty
from benchmark.metrics.retention import retention_curve


@dataclass(frozen=True, eq=False)
class RetentionCurves:
    """(N + 1,) retention curves of one error array, point j with the j most uncertain requests rejected.

    Attributes:
        submitted: ranked by the submitted U (its mean is the R-AUC).
        optimal: ranked by the error itself, the largest rejected first (its mean is ``r_auc_optimal``).
        random: the expected curve of an uninformative U, the line from mean(e) to 0 (mean ``r_auc_random``).
    """

    submitted: np.ndarray
    optimal: np.ndarray
    random: np.ndarray


def retention_curves(errors: np.ndarray, uncertainty: np.ndarray | None = None, *,
                     order: UncertaintyOrder | None = None) -> RetentionCurves:
    """The retention curve of ``errors`` by U and its optimal and random references.

    Args:
        errors: (N,) finite per-request errors, lower is better.
        uncertainty: (N,) finite U; or ``order``, a sort of it.

    Returns:
        Three (N + 1,) float64 curves; ``[nan]`` each when N = 0.
    """
    e = as_finite_vector(errors, "errors")
    n = e.shape[0]
    random = e.mean() * (n - np.arange(n + 1)) / n if n else np.array([np.nan])
    return RetentionCurves(retention_curve(e, uncertainty, order=order), retention_curve(e, e), random)


def shifted_share_curve(uncertainty: np.ndarray, is_ood: np.ndarray, *,
                        order: UncertaintyOrder | None = None) -> np.ndarray:
    """Share of shifted requests among those retained, the most certain retained first.

    Point j (j = 0 .. N) has the j most uncertain requests rejected; requests of equal U count as their
    group's share of shifted ones, as in the retention curve, so the curve does not depend on the input
    order. A useful U keeps the share below the overall share (point 0) when few requests are retained.

    Args:
        uncertainty: (N,) finite U; or ``order``, a sort of it.
        is_ood: (N,) bool, True for shifted requests.

    Returns:
        (N + 1,) float64 shares in [0, 1]; point N (nothing retained) is NaN.
    """
    flags = as_vector(is_ood, "is_ood").astype(np.float64)
    if order is None:
        order = sort_uncertainty(uncertainty)
    n = flags.shape[0]
    retained = n - np.arange(n + 1)
    share = np.full(n + 1, np.nan)
    if n:
        share[:n] = retention_curve(flags, order=order)[:n] * n / retained[:n]
    return share
