"""Pure NumPy metrics: displacement, likelihood, retention, OOD detection, scene bootstrap. No I/O.

Conventions follow the official Shifts scorer exactly as written down in ``spec/METRICS.md``; everything
beyond it (miss rate, Brier-minFDE, per-horizon errors, tie-grouped F-beta, bootstrap intervals) is an
extension and is named as one where it is defined.

Typical use::

    values = per_request_metrics(trajectories, weights, ground_truth, mode_mask)   # (N,) per metric
"""

from __future__ import annotations

from benchmark.metrics._checks import MetricInputError
from benchmark.metrics.displacement import HORIZONS_S, ade, displacement_errors, fde, horizon_steps
from benchmark.metrics.per_request import (
    EXTENSION_METRICS,
    LOG_2PI,
    LOWER_IS_BETTER,
    MISS_THRESHOLD_M,
    OFFICIAL_METRICS,
    metric_names,
    per_request_metrics,
)

__all__ = [
    "EXTENSION_METRICS",
    "HORIZONS_S",
    "LOG_2PI",
    "LOWER_IS_BETTER",
    "MISS_THRESHOLD_M",
    "OFFICIAL_METRICS",
    "MetricInputError",
    "ade",
    "displacement_errors",
    "fde",
    "horizon_steps",
    "metric_names",
    "per_request_metrics",
]
