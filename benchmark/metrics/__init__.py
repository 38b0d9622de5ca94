"""Pure NumPy metrics: displacement, likelihood, retention, OOD detection, scene bootstrap. No I/O.

Conventions follow the official Shifts scorer exactly; ``docs/metrics.md`` states each one with its source
in the Shifts devkit or paper. Everything beyond it (miss rate, Brier-minFDE, per-horizon errors,
tie-grouped F-beta, bootstrap intervals, Waymo's miss rate and mAP, calibration, the energy score, OOD PR-AUC)
is an extension and is named as one there and where it is defined.

Typical use::

    values = per_request_metrics(trajectories, weights, ground_truth, mode_mask)   # (N,) per metric
    headline = r_auc(values["cnll"], uncertainty)                                # lower is better
    aucs = r_auc_many(values, uncertainty)                                       # one sort of U for all
"""

from __future__ import annotations

from benchmark.metrics._checks import MetricInputError
from benchmark.metrics.bootstrap import (
    BootstrapEstimate,
    Interval,
    PairedBootstrapResult,
    SceneBootstrapResult,
    finite_percentile_interval,
    paired_bootstrap,
    paired_result,
    scene_bootstrap,
)
from benchmark.metrics.resampling import (
    iter_resample_counts,
    scene_codes,
    scene_resampled_scores,
    scene_resampled_scores_of,
)
from benchmark.metrics.calibration import ECE_BINS, Reliability, reliability, spearman
from benchmark.metrics.curves import RetentionCurves, retention_curves, shifted_share_curve
from benchmark.metrics.displacement import HORIZONS_S, ade, displacement_errors, fde, horizon_steps
from benchmark.metrics.fbeta import FBetaResult, f_beta_retention, official_retention_order
from benchmark.metrics.energy import mode_spread
from benchmark.metrics.mode_samples import RankedModes, first_true_positive, rank_modes
from benchmark.metrics.ood import ood_pr_auc, ood_roc_auc
from benchmark.metrics.per_request import (
    EXTENSION_METRICS,
    LOG_2PI,
    LOWER_IS_BETTER,
    MISS_THRESHOLD_M,
    OFFICIAL_METRICS,
    RequestScores,
    metric_names,
    per_request_metrics,
    score_requests,
)
from benchmark.metrics.ranking import UncertaintyOrder, sort_uncertainty
from benchmark.metrics.retention import (
    prediction_rejection_ratio,
    prr_of,
    r_auc,
    r_auc_many,
    r_auc_optimal,
    r_auc_random,
    r_auc_weighted,
    retention_curve,
)
from benchmark.metrics.multiplicity import CountScores, CountsLayout, counts_layout, score_counts
from benchmark.metrics.waymo import (
    MAP_BUCKETS,
    TRAJECTORY_TYPES,
    WAYMO,
    MapSamples,
    MeanAveragePrecision,
    WaymoConfig,
    WaymoHorizon,
    average_precision,
    map_samples,
    mean_average_precision,
    mean_average_precisions,
    mode_matches,
    speed_scale,
    trajectory_types,
)

__all__ = [
    "ECE_BINS",
    "EXTENSION_METRICS",
    "MAP_BUCKETS",
    "TRAJECTORY_TYPES",
    "WAYMO",
    "MapSamples",
    "MeanAveragePrecision",
    "RankedModes",
    "Reliability",
    "RequestScores",
    "WaymoConfig",
    "WaymoHorizon",
    "average_precision",
    "first_true_positive",
    "map_samples",
    "mean_average_precision",
    "mean_average_precisions",
    "mode_matches",
    "mode_spread",
    "ood_pr_auc",
    "rank_modes",
    "reliability",
    "score_requests",
    "spearman",
    "speed_scale",
    "trajectory_types",
    "HORIZONS_S",
    "LOG_2PI",
    "LOWER_IS_BETTER",
    "MISS_THRESHOLD_M",
    "OFFICIAL_METRICS",
    "BootstrapEstimate",
    "FBetaResult",
    "Interval",
    "MetricInputError",
    "PairedBootstrapResult",
    "RetentionCurves",
    "SceneBootstrapResult",
    "UncertaintyOrder",
    "ade",
    "displacement_errors",
    "f_beta_retention",
    "finite_percentile_interval",
    "fde",
    "horizon_steps",
    "iter_resample_counts",
    "metric_names",
    "ood_roc_auc",
    "paired_bootstrap",
    "paired_result",
    "per_request_metrics",
    "official_retention_order",
    "prediction_rejection_ratio",
    "prr_of",
    "r_auc",
    "r_auc_many",
    "r_auc_optimal",
    "r_auc_random",
    "r_auc_weighted",
    "CountScores",
    "CountsLayout",
    "counts_layout",
    "score_counts",
    "retention_curve",
    "retention_curves",
    "scene_bootstrap",
    "scene_codes",
    "scene_resampled_scores",
    "scene_resampled_scores_of",
    "shifted_share_curve",
    "sort_uncertainty",
]
