"""Every (request, mode) pair as one sample ranked by its confidence: the input of mAP and of calibration."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class RankedModes:
    """The valid modes of all requests in non-increasing order of weight; build with :func:`rank_modes`.

    Attributes:
        request: (M,) int64 request index of each sample.
        mode: (M,) int64 mode index of each sample.
        confidence: (M,) float64 weight of each sample, non-increasing. Samples of equal weight come in
            NumPy's sort order; nothing computed from them depends on it.
        index: (M,) int64 position of each sample in the flattened (N, K) arrays, ``request * K + mode``.
    """

    request: np.ndarray
    mode: np.ndarray
    confidence: np.ndarray
    index: np.ndarray

    def of(self, per_mode: np.ndarray) -> np.ndarray:
        """The (M,) values of an (N, K) array at the samples, in their order."""
        return np.take(np.asarray(per_mode).ravel(), self.index)


def rank_modes(weights: np.ndarray, mode_mask: np.ndarray | None = None) -> RankedModes:
    """Ranks every valid mode of every request by its weight, largest first.

    Args:
        weights: (N, K) mode weights (confidences), as submitted.
        mode_mask: (N, K) bool, True for real modes; None: all are.
    """
    w = np.asarray(weights)
    k = w.shape[1]
    flat = w.ravel()  # sorted in its own dtype: float32 weights sort faster and in the same order
    if mode_mask is None:
        order = np.argsort(flat)[::-1]
    else:
        valid = np.flatnonzero(np.asarray(mode_mask, dtype=bool))
        order = valid[np.argsort(flat[valid])[::-1]]
    return RankedModes(order // k, order % k, flat[order].astype(np.float64), order)


def first_true_positive(matches: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The true positive of each request and its duplicates, as Waymo's mAP counts them.

    Args:
        matches: (N, K) bool, modes that match the ground truth (padded modes False).
        weights: (N, K) confidences.

    Returns:
        ``(true_positive, duplicate)``, (N, K) bool each: the matching mode of largest weight (the lowest
        index among equal weights, which changes no AP: they rank together), and the other matching modes.
    """
    matches = np.asarray(matches, dtype=bool)
    best = np.argmax(np.where(matches, np.asarray(weights, dtype=np.float64), -np.inf), axis=1)
    true_positive = np.zeros_like(matches)
    rows = np.flatnonzero(matches.any(axis=1))
    true_positive[rows, best[rows]] = True
    return true_positive, matches & ~true_positive
