"""Scene-bootstrap intervals of F1-AUC and OOD ROC-AUC, which :func:`benchmark.metrics.scene_bootstrap` lacks.

Resamples are drawn as in :mod:`benchmark.metrics.resampling` (scenes uniformly with replacement, a drawn
scene keeps all of its requests, as many times as it was drawn: multiplicities from
:func:`~benchmark.metrics.iter_resample_counts`), so the same seed gives the same resamples as every
other interval and paired test. Each resample is scored from its multiplicities on one sort of U
(:mod:`benchmark.metrics.multiplicity`), in O(N):

- F-beta AUC, in the official retention order (ascending U, among equal U the later request first;
  copies of a request are adjacent). With TP_r the acceptable requests among the r retained and T all
  acceptable ones, ``F_r = (1 + b^2) TP_r / (b^2 T + r)`` (the devkit's P-R form, whose 1e-10 term
  changes nothing at this precision); the area is the trapezoid over fractions ``r / (M + 1)``, r = 0..M,
  with F_0 = 0, i.e. ``(sum_{r=1..M} F_r - F_M / 2) / (M + 1)`` for M copies in all. The closed form
  needs an integer b^2; any other beta is scored on the duplicated resample, one at a time.
- OOD ROC-AUC as the weighted Mann-Whitney statistic: ``sum_g P_g (N_<g + N_g / 2) / (P N)`` over runs g
  of equal U, with P_g, N_g the shifted / in-distribution copies in run g and N_<g those in lower runs.

Intervals are percentile intervals (``numpy.quantile``, linear) of the defined replicates, as elsewhere.
"""

from __future__ import annotations

import numpy as np

from benchmark.metrics import (
    Interval,
    finite_percentile_interval,
    iter_resample_counts,
    scene_codes,
    scene_resampled_scores,
)


def f_auc_interval(errors: np.ndarray, uncertainty: np.ndarray, groups: np.ndarray, *, threshold: float = 1.0,
                   beta: float = 1.0, n_resamples: int = 1000, confidence: float = 0.95, seed: int = 0) -> Interval:
    """Scene-bootstrap interval of the F-beta AUC of ``errors`` ranked by ``uncertainty``.

    Args:
        errors: (N,) per-request errors (weightedADE in metres for the leaderboard's F1-AUC).
        uncertainty: (N,) U, higher = less certain.
        groups: (N,) scene of each request.
        threshold: an error at or below it is acceptable (unit of ``errors``).
        beta: F-beta's beta.
        n_resamples: scene resamples.
        confidence: coverage.
        seed: seed of the resampling.

    Returns:
        The percentile interval; NaN ends when no resample has an acceptable request.
    """
    if float(beta) ** 2 != round(float(beta) ** 2):
        replicates = _f_auc_duplicated(errors, uncertainty, groups, threshold, beta, n_resamples, seed)
        return finite_percentile_interval(replicates, confidence)
    scores = scene_resampled_scores(groups, uncertainty, f_errors=errors, f_threshold=threshold, f_beta=beta,
                                    n_resamples=n_resamples, seed=seed)
    return finite_percentile_interval(scores.f_auc, confidence)


def ood_roc_auc_interval(uncertainty: np.ndarray, is_ood: np.ndarray, groups: np.ndarray, *,
                         n_resamples: int = 1000, confidence: float = 0.95, seed: int = 0) -> Interval:
    """Scene-bootstrap interval of the ROC-AUC of U as a detector of shifted requests (ties count 1/2).

    Args:
        uncertainty: (N,) U.
        is_ood: (N,) bool, True for shifted requests.
        groups: (N,) scene of each request.
        n_resamples, confidence, seed: as :func:`f_auc_interval`.

    Returns:
        The percentile interval; NaN ends when resamples lack one of the two classes.
    """
    scores = scene_resampled_scores(groups, uncertainty, is_ood=np.asarray(is_ood, bool), n_resamples=n_resamples,
                                    seed=seed)
    return finite_percentile_interval(scores.roc_auc, confidence)


def _f_auc_duplicated(errors: np.ndarray, uncertainty: np.ndarray, groups: np.ndarray, threshold: float,
                      beta: float, n_resamples: int, seed: int) -> np.ndarray:
    """(n_resamples,) F-beta AUC of each resample built out explicitly (any beta)."""
    codes, n_scenes = scene_codes(groups)
    retention = np.argsort(-np.asarray(uncertainty, np.float64), kind="mergesort")[::-1]
    accepted = (np.asarray(errors, np.float64) <= threshold)[retention].astype(np.float64)
    codes_sorted = codes[retention]
    b2 = beta * beta
    replicates = np.empty(n_resamples)
    done = 0
    for counts in iter_resample_counts(n_scenes, n_resamples, np.random.default_rng(seed)):
        for row in counts:
            copies = np.repeat(accepted, row[codes_sorted])
            m, tp = copies.shape[0], np.cumsum(copies)
            total = tp[-1] if m else 0.0
            if total == 0:
                replicates[done] = np.nan
            else:
                f = (1.0 + b2) * tp / (b2 * total + np.arange(1, m + 1))
                replicates[done] = (f.sum() - f[-1] / 2.0) / (m + 1.0)
            done += 1
    return replicates
