"""F-beta retention: the secondary Shifts uncertainty metric (``docs/metrics.md``, "F-beta").

Convention of the official scorer (devkit ``sdc/assessment.py``, ``f_beta_metrics``):

- acceptable[i] = errors[i] <= threshold (defaults threshold 1.0, beta 1.0, as ``sdc/config.py``).
- Requests are retained by ascending U; among equal U the request LATER in the input is retained first
  (the devkit sorts with ``np.argsort(-U, kind="mergesort")[::-1]``, a reversed stable sort). Ties are not
  grouped. ``group_ties=True`` is an extension: within a run of equal U every request counts as the run's
  fraction of acceptable ones, so the result does not depend on the input order.
- With r requests retained (r = 0 .. N): TP_r = acceptable among them, P_r = TP_r / r, R_r = TP_r / TP_N,
  ``F_r = (1 + b^2) P_r R_r / (b^2 P_r + R_r + 1e-10)``, and F_0 = 0 (the devkit's appended point P = 1,
  R = 0).
- Index convention used here: ``curve[r] = F_r`` at retention fraction ``retention[r] = r / (N + 1)``, so
  the fractions run over 0 .. N / (N + 1), never reaching 1, exactly as the devkit's
  ``np.arange(N + 1) / (N + 1)``.
- F-AUC is the trapezoid area of ``curve`` over ``retention`` (the devkit's ``sklearn.metrics.auc`` on the
  reversed arrays; summed in the same order here). F95 is ``curve[int(0.95 * (N + 1))]``, i.e. F with
  ``int(0.95 (N + 1))`` requests retained, the float expression evaluated exactly as in the devkit.
- When no request is acceptable (or N = 0) recall is undefined: F-AUC and F95 are NaN (the devkit gives
  NaN with a warning), and so is every curve point but ``curve[0] = 0``.

Higher F-AUC and F95 are better.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.metrics._checks import MetricInputError, as_finite_vector
from benchmark.metrics.ranking import sort_uncertainty

F_EPS = 1e-10  # the devkit's term in the F denominator


def official_retention_order(uncertainty: np.ndarray) -> np.ndarray:
    """(N,) the devkit's retention order: ascending U, among equal U the later request first."""
    return np.argsort(-np.asarray(uncertainty, dtype=np.float64), kind="mergesort")[::-1]


@dataclass(frozen=True, eq=False)
class FBetaResult:
    """F-beta retention of one error array (module docstring for every convention).

    Attributes:
        f_auc: area under F over retention fractions 0 .. N / (N + 1); NaN if nothing is acceptable.
            Higher is better.
        f95: F with ``int(0.95 (N + 1))`` requests retained; NaN if nothing is acceptable.
        curve: (N + 1,) float64, ``curve[r]`` = F with the r most certain requests retained.
        retention: (N + 1,) float64, ``r / (N + 1)``.
        threshold: the error at or below which a prediction is acceptable (unit of the errors).
        beta: weight of recall against precision.
        group_ties: whether runs of equal U were grouped (an extension; False is the Shifts order).
    """

    f_auc: float
    f95: float
    curve: np.ndarray
    retention: np.ndarray
    threshold: float
    beta: float
    group_ties: bool


def f_beta_retention(
    errors: np.ndarray,
    uncertainty: np.ndarray,
    *,
    threshold: float = 1.0,
    beta: float = 1.0,
    group_ties: bool = False,
    retention_order: np.ndarray | None = None,
) -> FBetaResult:
    """F-beta retention curve, F-AUC and F95 of ``errors`` ranked by ``uncertainty``.

    Args:
        errors: (N,) finite per-request errors (e.g. weighted_ade, metres).
        uncertainty: (N,) finite U, higher = less certain.
        threshold: acceptable means ``errors <= threshold``.
        beta: F-beta's beta (1 = F1).
        group_ties: False (default) reproduces the official order among equal U; True is the
            order-independent extension.
        retention_order: (N,) the official retention order of this U, ``argsort(-U, kind="mergesort")[::-1]``,
            when the caller has it (shared by several error arrays); computed here otherwise.

    Returns:
        An :class:`FBetaResult`.

    Raises:
        MetricInputError: shapes differ or a value is not finite.
    """
    e = as_finite_vector(errors, "errors")
    u = as_finite_vector(uncertainty, "uncertainty", e.shape[0])
    if not np.isfinite(beta) or not np.isfinite(threshold):
        raise MetricInputError(f"threshold and beta must be finite; got threshold={threshold!r}, beta={beta!r}")
    n = e.shape[0]
    acceptable = e <= threshold
    if group_ties:
        order = sort_uncertainty(u)
        accepted = acceptable[order.order].astype(np.float64)
        if order.has_ties:
            fraction = np.add.reduceat(accepted, order.group_starts) / order.group_sizes
            accepted = fraction[order.group_of_sorted]
    else:
        if retention_order is None:
            retention_order = official_retention_order(u)
        accepted = acceptable[retention_order].astype(np.float64)
    true_pos = np.cumsum(accepted)
    retention = np.arange(n + 1) / (n + 1)
    curve = np.full(n + 1, np.nan)
    curve[0] = 0.0
    f_auc = f95 = float("nan")
    if n and true_pos[-1] > 0:
        precision = true_pos / np.arange(1, n + 1)
        recall = true_pos / true_pos[-1]
        b2 = beta**2
        curve[1:] = (1 + b2) * precision * recall / (precision * b2 + recall + F_EPS)
        f_auc = -float(np.trapezoid(curve[::-1], retention[::-1]))
        f95 = float(curve[int(0.95 * (n + 1))])
    curve.flags.writeable = False
    retention.flags.writeable = False
    return FBetaResult(
        f_auc=f_auc,
        f95=f95,
        curve=curve,
        retention=retention,
        threshold=float(threshold),
        beta=float(beta),
        group_ties=bool(group_ties),
    )
