"""How well U separates shifted from in-distribution requests (``docs/metrics.md``, "Subsets")."""

from __future__ import annotations

import numpy as np

from benchmark.metrics._checks import MetricInputError, as_vector
from benchmark.metrics.ranking import UncertaintyOrder, sort_uncertainty


def ood_roc_auc(uncertainty: np.ndarray, is_ood: np.ndarray, *, order: UncertaintyOrder | None = None) -> float:
    """ROC-AUC of U as a detector of shifted requests (higher U should mean shifted).

    Computed as the Mann-Whitney statistic: the probability that a random shifted request has a higher U
    than a random in-distribution one, a tie counting one half,
    ``AUC = (sum of the average ranks of the shifted - n1 (n1 + 1) / 2) / (n1 n0)``. This is the value of
    ``sklearn.metrics.roc_auc_score(is_ood, U)`` that the Shifts devkit reports. Higher is better;
    0.5 is chance.

    Args:
        uncertainty: (N,) finite U.
        is_ood: (N,) bool (or 0/1 integers), True for shifted requests.
        order: a precomputed sort of U to reuse.

    Returns:
        ROC-AUC in [0, 1]; NaN when either class is empty.

    Raises:
        MetricInputError: shapes differ, U is not finite, or ``is_ood`` is not boolean.
    """
    labels, order = _labels_and_order(uncertainty, is_ood, order)
    n_pos = int(labels.sum())
    n_neg = labels.shape[0] - n_pos
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    # Average ranks are multiples of 1/2 below 2**52, so this sum is exact.
    rank_sum = float(order.average_ranks()[labels].sum())
    return (rank_sum - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg)


def ood_pr_auc(uncertainty: np.ndarray, is_ood: np.ndarray, *, order: UncertaintyOrder | None = None) -> float:
    """Area under the precision-recall curve of U as a detector of shifted requests, shifted positive (an extension).

    Every distinct U is a threshold (requests with U at or above it are flagged shifted), and the area is
    the step sum ``sum_n (R_n - R_(n-1)) P_n`` over thresholds in descending order, the value
    ``sklearn.metrics.average_precision_score(is_ood, U)`` gives. Higher is better; an uninformative U
    scores about the share of shifted requests.

    Args:
        uncertainty: (N,) finite U. is_ood: (N,) bool, True for shifted requests. order: a precomputed sort.

    Returns:
        The area in [0, 1]; NaN when either class is empty.
    """
    labels, order = _labels_and_order(uncertainty, is_ood, order)
    n_pos = int(labels.sum())
    if n_pos == 0 or n_pos == labels.shape[0]:
        return float("nan")
    positives = np.add.reduceat(labels[order.order].astype(np.int64), order.group_starts)[::-1]  # highest U first
    flagged = np.cumsum(order.group_sizes[::-1])
    true_flagged = np.cumsum(positives)
    return float(np.sum(positives * (true_flagged / flagged)) / n_pos)


def _labels_and_order(uncertainty: np.ndarray, is_ood: np.ndarray,
                      order: UncertaintyOrder | None) -> tuple[np.ndarray, UncertaintyOrder]:
    """is_ood as a bool vector (bool, or 0/1 integers) and the sort of U, checked to be of one length."""
    labels = as_vector(is_ood, "is_ood")
    if labels.dtype != np.bool_:
        if labels.dtype.kind not in "iu" or np.any((labels != 0) & (labels != 1)):
            raise MetricInputError(f"is_ood must be boolean (or 0/1 integers); got dtype {labels.dtype}")
        labels = labels.astype(bool)
    if order is None:
        order = sort_uncertainty(uncertainty)
    if order.n != labels.shape[0]:
        raise MetricInputError(
            f"uncertainty and is_ood must have the same length N; got {order.n} and {labels.shape[0]}"
        )
    return labels, order
