"""Waymo Open Motion's speed-scaled miss rate and (soft) mAP at the Shifts horizons (an extension).

The definitions are those of the Waymo Open Dataset's motion metrics (waymo-research/waymo-open-dataset,
``src/waymo_open_dataset/metrics/motion_metrics.cc``, ``motion_metrics_utils.cc``,
``protos/motion_metrics.proto``), applied to what a Shifts ground truth holds: positions only, so the
speed and headings Waymo reads from its tracks are taken from the positions here. ``docs/metrics.md``,
"Waymo-style miss rate and mAP", states every rule and each difference from Waymo's scorer.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from benchmark.formats.types import STEP_S
from benchmark.metrics.mode_samples import RankedModes, first_true_positive


@dataclass(frozen=True)
class WaymoHorizon:
    """One measurement horizon of the miss rate and mAP.

    Attributes:
        horizon_s: seconds after the current time.
        steps: its 1-based step count at 5 Hz (the position compared is ``trajectory[:, steps - 1]``).
        lateral_m, longitudinal_m: the match thresholds at a speed scale of 1, metres.
    """

    horizon_s: int
    steps: int
    lateral_m: float
    longitudinal_m: float


@dataclass(frozen=True)
class WaymoConfig:
    """Waymo's challenge settings (``GetChallengeConfig``) at the Shifts horizons, and the harness's heading rule.

    Attributes:
        horizons: Waymo's 3 s and 5 s thresholds (its 8 s lies beyond the Shifts horizon).
        speed_lower_mps, speed_upper_mps: below the lower speed the thresholds are scaled by ``scale_lower``,
            above the upper by ``scale_upper``, linearly in between.
        heading_baseline_m: a heading is the direction from the latest earlier position at least this far
            away; a shorter baseline would read a standing vehicle's tracking jitter as a heading.
    """

    horizons: tuple[WaymoHorizon, ...] = (WaymoHorizon(3, 15, 1.0, 2.0), WaymoHorizon(5, 25, 1.8, 3.6))
    speed_lower_mps: float = 1.4
    speed_upper_mps: float = 11.0
    scale_lower: float = 0.5
    scale_upper: float = 1.0
    heading_baseline_m: float = 0.5


WAYMO = WaymoConfig()
# Waymo's TrajectoryType, in its enum order; the mAP bins right U-turns with right turns
TRAJECTORY_TYPES = ("stationary", "straight", "straight_left", "straight_right", "left_u_turn", "left_turn",
                    "right_u_turn", "right_turn")
MAP_BUCKETS = tuple(t for t in TRAJECTORY_TYPES if t != "right_u_turn")
# ClassifyTrack's parameters (motion_metrics_utils.cc)
_STATIONARY_SPEED_MPS = 2.0
_STATIONARY_DISPLACEMENT_M = 3.0
_STRAIGHT_LATERAL_M = 2.5
_STRAIGHT_HEADING_RAD = math.pi / 6.0


def horizons_for(num_steps: int, config: WaymoConfig = WAYMO) -> tuple[WaymoHorizon, ...]:
    """The horizons of ``config`` that fit in trajectories of ``num_steps`` steps."""
    return tuple(h for h in config.horizons if h.steps <= num_steps)


def speed_scale(speed_mps: np.ndarray, config: WaymoConfig = WAYMO) -> np.ndarray:
    """Waymo's ``SpeedScaleFactor``: ``scale_lower`` below the lower speed, ``scale_upper`` above the upper,
    linear in between (0.5 at 0 and 1.4 m/s, 0.75 at 6.2 m/s, 1.0 at 11 m/s by default). (N,) -> (N,)."""
    fraction = (np.asarray(speed_mps, dtype=np.float64) - config.speed_lower_mps) / (
        config.speed_upper_mps - config.speed_lower_mps)
    return config.scale_lower + (config.scale_upper - config.scale_lower) * np.clip(fraction, 0.0, 1.0)


def initial_speed(ground_truth: np.ndarray) -> np.ndarray:
    """(N,) speed at the current time, m/s: the first future step's distance from the agent (the origin) over
    0.2 s. Waymo reads the track's velocity; a Shifts ground truth has only positions."""
    first = np.asarray(ground_truth, dtype=np.float64)[:, 0]
    return np.hypot(first[:, 0], first[:, 1]) / STEP_S


def path_heading(ground_truth: np.ndarray, index: int, baseline_m: float = WAYMO.heading_baseline_m) -> np.ndarray:
    """(N,) heading (radians, agent frame) of the ground truth at 0-based step ``index``.

    The direction from the latest earlier position (the agent's current position, the origin, included)
    at least ``baseline_m`` away; 0 (the agent's current heading) when there is none.
    """
    direction = path_direction(ground_truth, index, baseline_m)
    return np.arctan2(direction[:, 1], direction[:, 0])


def path_direction(ground_truth: np.ndarray, index: int, baseline_m: float = WAYMO.heading_baseline_m) -> np.ndarray:
    """(N, 2) unit vector of :func:`path_heading`; (1, 0) where there is no earlier position far enough."""
    gt = np.asarray(ground_truth, dtype=np.float64)
    here = gt[:, index]
    direction = np.zeros((gt.shape[0], 2))
    direction[:, 0] = 1.0
    todo = np.arange(gt.shape[0])
    for earlier in range(index - 1, -2, -1):  # -1: the origin; a moving agent stops at the first step back
        delta = here[todo] - (gt[todo, earlier] if earlier >= 0 else 0.0)
        length_sq = delta[:, 0] ** 2 + delta[:, 1] ** 2
        far = length_sq >= baseline_m**2
        direction[todo[far]] = delta[far] / np.sqrt(length_sq[far])[:, None]
        todo = todo[~far]
        if not todo.size:
            break
    return direction


def mode_matches(trajectories: np.ndarray, ground_truth: np.ndarray, horizon: WaymoHorizon,
                 mode_mask: np.ndarray | None = None, config: WaymoConfig = WAYMO) -> np.ndarray:
    """Whether each mode matches the ground truth at ``horizon`` (Waymo's ``IsTruePositive``).

    The displacement at the horizon is rotated into the ground truth's heading there; each component,
    divided by the speed scale of :func:`speed_scale` at :func:`initial_speed`, must be within its
    threshold (lateral along y, longitudinal along x; equal counts as within).

    Args:
        trajectories: (N, K, T, 2) predicted positions, metres. ground_truth: (N, T, 2).
        horizon: one of ``config.horizons``; ``horizon.steps <= T``.
        mode_mask: (N, K) bool, True for real modes; padded modes never match.

    Returns:
        (N, K) bool.
    """
    return matches_at(trajectories, ground_truth, (horizon,), mode_mask, config)[horizon.horizon_s]


def matches_at(trajectories: np.ndarray | None, ground_truth: np.ndarray, horizons: tuple[WaymoHorizon, ...],
               mode_mask: np.ndarray | None = None, config: WaymoConfig = WAYMO,
               displacement: np.ndarray | None = None) -> dict[int, np.ndarray]:
    """:func:`mode_matches` at each of ``horizons`` (keyed by ``horizon_s``), the speed scale computed once.

    ``displacement`` (N, K, len(horizons), 2), the predicted less the observed positions at the horizons'
    steps in float64, may be given instead of ``trajectories`` (the per-request pass has it at hand).
    """
    gt = np.asarray(ground_truth, dtype=np.float64)
    scale = speed_scale(initial_speed(gt), config)[:, None]
    out = {}
    for j, horizon in enumerate(horizons):
        s = horizon.steps - 1
        direction = path_direction(gt, s, config.heading_baseline_m)
        if displacement is not None:
            d = displacement[:, :, j]
        else:
            d = np.asarray(trajectories)[:, :, s].astype(np.float64) - gt[:, None, s]  # (N, K, 2)
        cos, sin = direction[:, :1], direction[:, 1:]  # of the heading
        longitudinal = np.abs(d[..., 0] * cos + d[..., 1] * sin) / scale
        lateral = np.abs(d[..., 1] * cos - d[..., 0] * sin) / scale
        match = (lateral <= horizon.lateral_m) & (longitudinal <= horizon.longitudinal_m)
        out[horizon.horizon_s] = match if mode_mask is None else match & np.asarray(mode_mask, dtype=bool)
    return out


def trajectory_types(ground_truth: np.ndarray, config: WaymoConfig = WAYMO) -> np.ndarray:
    """(N,) int8 index into :data:`TRAJECTORY_TYPES`: Waymo's ``ClassifyTrack`` of each ground truth.

    The start state is the agent's current one (the origin, heading 0, :func:`initial_speed`); the end
    state is the last step, with :func:`path_heading` and the speed of its last step. Stationary when both
    speeds are below 2 m/s and the end is within 3 m; straight when the heading changed by less than
    30 degrees and the end is within 2.5 m laterally (else straight left or right); otherwise a left or
    right turn by the side of the end, a U-turn when the end is behind the start.
    """
    gt = np.asarray(ground_truth, dtype=np.float64)
    end = gt[:, -1]
    last_step = end - gt[:, -2] if gt.shape[1] > 1 else end
    max_speed = np.maximum(initial_speed(gt), np.hypot(last_step[:, 0], last_step[:, 1]) / STEP_S)
    turned = path_heading(gt, gt.shape[1] - 1, config.heading_baseline_m)
    turned = (turned + math.pi) % (2 * math.pi) - math.pi  # Waymo's NormalizeAngle, [-pi, pi)
    dx, dy = end[:, 0], end[:, 1]
    straight = np.abs(turned) < _STRAIGHT_HEADING_RAD
    choices = [
        (max_speed < _STATIONARY_SPEED_MPS) & (np.hypot(dx, dy) < _STATIONARY_DISPLACEMENT_M),
        straight & (np.abs(dy) < _STRAIGHT_LATERAL_M),
        straight & (dy >= 0),
        straight,
        (dy >= 0) & (dx < 0),
        dy >= 0,
        dx < 0,
    ]
    names = ("stationary", "straight", "straight_left", "straight_right", "left_u_turn", "left_turn", "right_u_turn")
    codes = [TRAJECTORY_TYPES.index(name) for name in names]
    return np.select(choices, codes, TRAJECTORY_TYPES.index("right_turn")).astype(np.int8)


@dataclass(frozen=True)
class MeanAveragePrecision:
    """mAP over the trajectory-type buckets present, with each bucket's request count and AP."""

    value: float
    buckets: dict[str, tuple[int, float]]


@dataclass(frozen=True, eq=False)
class MapSamples:
    """Every valid mode of every request as an mAP sample at one horizon; build with :func:`map_samples`.

    Samples are grouped by bucket (:data:`MAP_BUCKETS` order), each bucket's in non-increasing order of
    confidence; bucket b holds samples ``starts[b]:starts[b + 1]``.

    Attributes:
        request: (M,) int64 request of each sample. confidence: (M,) its weight.
        true_positive, duplicate: (M,) bool: the request's matching mode of largest weight, and its other
            matching modes (see :func:`~benchmark.metrics.mode_samples.first_true_positive`).
        starts: (B + 1,) int64 bucket boundaries. request_bucket: (N,) int64 bucket of each request.
    """

    request: np.ndarray
    confidence: np.ndarray
    true_positive: np.ndarray
    duplicate: np.ndarray
    starts: np.ndarray
    request_bucket: np.ndarray


def map_samples(ranked: RankedModes, matches: np.ndarray | Mapping[int, np.ndarray], weights: np.ndarray,
                types: np.ndarray) -> MapSamples | dict[int, MapSamples]:
    """The mAP samples of one horizon, or of each horizon of a mapping (grouped by bucket once for all).

    Args:
        ranked: :func:`~benchmark.metrics.mode_samples.rank_modes` of ``weights`` (and the mode mask).
        matches: (N, K) bool, :func:`mode_matches` at the horizon; or horizon (s) -> such an array.
        weights: (N, K) confidences. types: (N,) :func:`trajectory_types` of the ground truth.
    """
    to_bucket = np.array([MAP_BUCKETS.index("right_turn" if t == "right_u_turn" else t) for t in TRAJECTORY_TYPES],
                         dtype=np.int8)
    request_bucket = to_bucket[np.asarray(types, dtype=np.int64)]
    by_bucket = np.argsort(request_bucket[ranked.request], kind="stable")  # keeps the confidence order inside
    r, flat = ranked.request[by_bucket], ranked.index[by_bucket]
    starts = np.searchsorted(request_bucket[r], np.arange(len(MAP_BUCKETS) + 1))
    confidence, request_bucket = ranked.confidence[by_bucket], request_bucket.astype(np.int64)

    def of(m: np.ndarray) -> MapSamples:
        tp, duplicate = first_true_positive(m, weights)
        return MapSamples(r, confidence, np.take(tp.ravel(), flat), np.take(duplicate.ravel(), flat), starts,
                          request_bucket)

    return {h: of(m) for h, m in matches.items()} if isinstance(matches, Mapping) else of(matches)


def average_precision(true_positive: np.ndarray, confidence: np.ndarray, n_truth: int) -> float:
    """Waymo's AP of samples in non-increasing order of ``confidence`` (``ComputeMeanAveragePrecision``).

    Among equal confidences the false positives count first. Precision is interpolated as Waymo does (and
    PASCAL VOC since 2010): at each recall, the largest precision at that recall or above; AP is the area
    under that curve, up to the last recall reached.

    Args:
        true_positive: (M,) bool. confidence: (M,) non-increasing.
        n_truth: requests whose true positive could be found (the recall's denominator), > 0.
    """
    if true_positive.shape[0] == 0:
        return 0.0
    starts = _tie_starts(confidence)
    tp = np.add.reduceat(true_positive, starts, dtype=np.int64)
    return _average_precision(tp, np.diff(np.append(starts, true_positive.shape[0])) - tp, n_truth)


def _tie_starts(confidence: np.ndarray) -> np.ndarray:
    """Where each run of equal values of the non-empty, non-increasing ``confidence`` starts."""
    return np.flatnonzero(np.concatenate([[True], confidence[1:] != confidence[:-1]]))


def _average_precision(tp_per_group: np.ndarray, fp_per_group: np.ndarray, n_truth: int) -> float:
    """:func:`average_precision` from the true and false positives of each run of equal confidence, in order."""
    total = int(tp_per_group.sum())
    if total == 0:
        return 0.0
    size = tp_per_group + fp_per_group
    before = np.cumsum(size) - size  # samples ranked above each run
    group = np.repeat(np.arange(size.shape[0]), tp_per_group)  # run of each true positive, in order
    within = np.arange(1, total + 1) - (np.cumsum(tp_per_group) - tp_per_group)[group]  # j = 1 .. tp of its run
    # the j-th true positive of a run sits after all of the run's false positives
    precision = np.arange(1, total + 1) / (before[group] + fp_per_group[group] + within)
    return float(np.maximum.accumulate(precision[::-1]).sum() / n_truth)


def mean_average_precision(samples: MapSamples, rows: np.ndarray | None = None,
                           soft: bool = False) -> MeanAveragePrecision:
    """Waymo's mAP (``soft=True``: soft mAP) of the requests ``rows`` selects.

    Every mode is a prediction ranked by its weight across requests. In each request the matching mode
    of the largest weight is a true positive; every other mode is a false positive, except that soft mAP
    leaves out the other matching modes instead. AP (:func:`average_precision`) is computed per bucket of
    :data:`MAP_BUCKETS` over the requests of that trajectory type; mAP is the mean over the buckets that
    hold a request.

    Args:
        samples: :func:`map_samples` of the horizon.
        rows: (N,) bool selecting the requests (a subset); None for all.

    Returns:
        the mAP (NaN without requests) and ``buckets``: name -> (requests, AP) of each bucket present.
    """
    return mean_average_precisions({0: samples}, rows)[0, soft]


def mean_average_precisions(samples: Mapping[int, MapSamples], rows: np.ndarray | None = None
                            ) -> dict[tuple[int, bool], MeanAveragePrecision]:
    """:func:`mean_average_precision` and its soft variant at every horizon of ``samples`` (the
    :func:`map_samples` of one ranking), keyed ``(horizon, soft)``; the subset's samples are selected once."""
    if not samples:
        return {}
    first = next(iter(samples.values()))
    selected = None if rows is None else np.asarray(rows, dtype=bool)[first.request]
    counts = np.bincount(first.request_bucket if rows is None else first.request_bucket[rows],
                         minlength=len(MAP_BUCKETS))
    aps: dict[tuple[int, bool], dict[str, tuple[int, float]]] = {(h, soft): {} for h in samples for soft in (0, 1)}
    for b, name in enumerate(MAP_BUCKETS):
        if counts[b] == 0:
            continue
        n_truth, part = int(counts[b]), slice(first.starts[b], first.starts[b + 1])
        keep = None if selected is None else selected[part]
        confidence = first.confidence[part] if keep is None else first.confidence[part][keep]
        starts = _tie_starts(confidence)  # the same runs for every horizon
        size = np.diff(np.append(starts, confidence.shape[0]))
        for h, s in samples.items():
            tp, duplicate = s.true_positive[part], s.duplicate[part]
            if keep is not None:
                tp, duplicate = tp[keep], duplicate[keep]
            tp_runs = np.add.reduceat(tp, starts, dtype=np.int64)
            fp_runs = size - tp_runs
            aps[h, False][name] = (n_truth, _average_precision(tp_runs, fp_runs, n_truth))
            # soft mAP: the duplicates, false positives all, leave their runs
            fp_runs -= np.add.reduceat(duplicate, starts, dtype=np.int64)
            aps[h, True][name] = (n_truth, _average_precision(tp_runs, fp_runs, n_truth))
    return {(h, bool(soft)): MeanAveragePrecision(float(np.mean([ap for _, ap in buckets.values()])) if buckets
                                                  else math.nan, buckets)
            for (h, soft), buckets in aps.items()}
