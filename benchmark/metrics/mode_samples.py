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
    """

    request: np.ndarray
    mode: np.ndarray
    confidence: np.ndarray

    def where(self, rows: np.ndarray) -> RankedModes:
        """The samples of the requests that the (N,) bool ``rows`` selects, in the same order."""
        keep = np.asarray(rows, dtype=bool)[self.request]
        return RankedModes(self.request[keep], self.mode[keep], self.confidence[keep])


def rank_modes(weights: np.ndarray, mode_mask: np.ndarray | None = None) -> RankedModes:
    """Ranks every valid mode of every request by its weight, largest first.

    Args:
        weights: (N, K) mode weights (confidences), as submitted.
        mode_mask: (N, K) bool, True for real modes; None: all are.
    """
    w = np.asarray(weights, dtype=np.float64)
    k = w.shape[1]
    flat = w.ravel()
    valid = np.arange(flat.shape[0]) if mode_mask is None else np.flatnonzero(np.asarray(mode_mask, dtype=bool))
    order = valid[np.argsort(-flat[valid])]
    return RankedModes(order // k, order % k, flat[order])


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
