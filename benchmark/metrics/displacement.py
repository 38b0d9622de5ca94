"""Per-mode displacement errors: the building blocks of every trajectory metric.

Definitions (``docs/metrics.md``, "Per-request metrics"; Shifts devkit ``ysdc_dataset_api/evaluation/metrics.py``):

    d[i, k, t] = || p[i, k, t] - g[i, t] ||          Euclidean, metres
    ADE[i, k]  = (1 / T) sum_t d[i, k, t]
    FDE[i, k]  = d[i, k, T - 1]                       no 1/T

These functions hold all N requests in memory at once and return one value per mode (as av2's
``compute_ade``/``compute_fde`` do); aggregation over modes and requests happens elsewhere.
:func:`benchmark.metrics.per_request_metrics` computes the same quantities chunk by chunk.
"""

from __future__ import annotations

import numpy as np

from benchmark.formats.types import STEP_S
from benchmark.metrics._checks import MetricInputError, shape_str

HORIZONS_S = (1, 2, 3, 4, 5)  # the per-horizon extension metrics, in seconds


def check_shapes(
    trajectories: np.ndarray,
    ground_truth: np.ndarray,
    weights: np.ndarray | None = None,
    mode_mask: np.ndarray | None = None,
) -> tuple[int, int, int]:
    """Checks that the arrays agree on N, K and T and returns ``(N, K, T)``.

    Args:
        trajectories: (N, K, T, 2) predicted modes.
        ground_truth: (N, T, 2) observed futures.
        weights: optional (N, K) mode weights.
        mode_mask: optional (N, K) bool, True for real modes.

    Raises:
        MetricInputError: naming the array, the expected and the found shape.
    """
    if trajectories.ndim != 4 or trajectories.shape[-1] != 2:
        raise MetricInputError(
            f"trajectories must have shape (N, K, T, 2); got {shape_str(trajectories.shape)}"
        )
    n, k, t, _ = trajectories.shape
    if k < 1 or t < 1:
        shape = shape_str(trajectories.shape)
        raise MetricInputError(f"trajectories need K >= 1 modes and T >= 1 steps; got {shape}")
    if ground_truth.shape != (n, t, 2):
        raise MetricInputError(
            f"ground_truth must have shape (N, T, 2) = {shape_str((n, t, 2))} to match trajectories "
            f"{shape_str(trajectories.shape)}; got {shape_str(ground_truth.shape)}"
        )
    for name, arr in (("weights", weights), ("mode_mask", mode_mask)):
        if arr is not None and arr.shape != (n, k):
            raise MetricInputError(
                f"{name} must have shape (N, K) = {shape_str((n, k))} to match trajectories "
                f"{shape_str(trajectories.shape)}; got {shape_str(arr.shape)}"
            )
    if mode_mask is not None and mode_mask.dtype != np.bool_:
        raise MetricInputError(f"mode_mask must be a bool array; got dtype {mode_mask.dtype}")
    return n, k, t


def horizon_steps(num_steps: int) -> dict[int, int]:
    """Maps each extension horizon (seconds) that fits in ``num_steps`` to its step count.

    Horizon h seconds covers the first ``round(h / STEP_S)`` steps (5 h at 5 Hz); with T = 25 all of
    1 s .. 5 s fit and 5 s is the whole trajectory.
    """
    steps = {h: int(round(h / STEP_S)) for h in HORIZONS_S}
    return {h: s for h, s in steps.items() if s <= num_steps}


def displacement_errors(trajectories: np.ndarray, ground_truth: np.ndarray) -> np.ndarray:
    """Euclidean distance of every mode to the ground truth at every step.

    Args:
        trajectories: (N, K, T, 2) predicted positions, metres (float32 or float64).
        ground_truth: (N, T, 2) observed positions, metres.

    Returns:
        (N, K, T) float64 ``sqrt(dx**2 + dy**2)``, metres; the same rounding as ``np.linalg.norm(axis=-1)``.
    """
    trajectories = np.asarray(trajectories)
    ground_truth = np.asarray(ground_truth)
    check_shapes(trajectories, ground_truth)
    diff = trajectories.astype(np.float64) - ground_truth.astype(np.float64, copy=False)[:, None]
    np.multiply(diff, diff, out=diff)
    return np.sqrt(diff[..., 0] + diff[..., 1])


def ade(trajectories: np.ndarray, ground_truth: np.ndarray) -> np.ndarray:
    """Average displacement error of every mode, ``(1 / T) sum_t d[i, k, t]``.

    Args:
        trajectories: (N, K, T, 2) predicted positions, metres.
        ground_truth: (N, T, 2) observed positions, metres.

    Returns:
        (N, K) float64, metres. Lower is better.
    """
    return displacement_errors(trajectories, ground_truth).mean(axis=-1)


def fde(trajectories: np.ndarray, ground_truth: np.ndarray) -> np.ndarray:
    """Final displacement error of every mode, ``d[i, k, T - 1]``.

    Args:
        trajectories: (N, K, T, 2) predicted positions, metres.
        ground_truth: (N, T, 2) observed positions, metres.

    Returns:
        (N, K) float64, metres. Lower is better.
    """
    trajectories = np.asarray(trajectories)
    return displacement_errors(trajectories[:, :, -1:], np.asarray(ground_truth)[:, -1:])[..., 0]
