"""Confidence intervals and paired comparisons by resampling scenes (an extension to the Shifts scorer).

Requests of one scene share the road, the weather and often each other's futures, so they are not
independent; resampling requests would understate the uncertainty of every aggregate. Here a resample
draws the G scenes uniformly with replacement (resample j: ``rng.integers(0, G, size=G)``, the j-th such
call on the generator) and keeps every request of a drawn scene, as many times as the scene was drawn.

Each resample is scored exactly, without building the duplicated arrays: with c_s the times scene s was
drawn, a mean is ``sum_s c_s X_s / sum_s c_s n_s`` (X_s, n_s: the scene's sum and request count, one
matrix product for all resamples of a batch), and an R-AUC is the multiplicity form of
:func:`benchmark.metrics.retention.r_auc_weighted` over one shared sort of U.

Intervals are percentile intervals: the ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles of
the replicates (``numpy.quantile``, linear interpolation).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from benchmark.metrics._checks import MetricInputError, as_finite_vector, as_vector
from benchmark.metrics.ranking import UncertaintyOrder, sort_uncertainty
from benchmark.metrics.retention import counts_layout, r_auc, r_auc_of_counts

_BATCH_ELEMENTS = 1 << 21  # resamples x scenes per count matrix: bounds memory at about 16 MB


@dataclass(frozen=True)
class Interval:
    """A closed interval ``[low, high]`` in the unit of its statistic."""

    low: float
    high: float

    def __contains__(self, value: float) -> bool:
        return self.low <= value <= self.high


@dataclass(frozen=True, eq=False)
class BootstrapEstimate:
    """One statistic with its scene-bootstrap interval.

    Attributes:
        estimate: the statistic on the observed requests (each once).
        interval: percentile interval of the replicates at the result's confidence.
        std_error: standard deviation of the replicates (ddof = 1); NaN with one resample.
        replicates: (n_resamples,) float64, read-only, the statistic on each resample.
    """

    estimate: float
    interval: Interval
    std_error: float
    replicates: np.ndarray = field(repr=False)


@dataclass(frozen=True, eq=False)
class SceneBootstrapResult:
    """Intervals of several means and R-AUCs from the same scene resamples.

    Attributes:
        means: name -> estimate of the mean of that per-request array.
        r_auc: name -> estimate of the R-AUC of that error array under the shared U.
        n_resamples: number of resamples.
        confidence: coverage of every interval, e.g. 0.95.
        n_scenes: number of distinct scenes G.
        seed: the integer seed, or None when a Generator was passed in.
    """

    means: Mapping[str, BootstrapEstimate]
    r_auc: Mapping[str, BootstrapEstimate]
    n_resamples: int
    confidence: float
    n_scenes: int
    seed: int | None


@dataclass(frozen=True, eq=False)
class PairedBootstrapResult:
    """Difference ``a - b`` of one statistic between two submissions scored on the same requests.

    Attributes:
        statistic: ``"mean"`` or ``"r_auc"``.
        estimate_a, estimate_b: the statistic of each submission on the observed requests.
        difference: ``estimate_a - estimate_b``.
        interval: percentile interval of the resampled differences.
        p_value: two-sided percentile-bootstrap p-value of "no difference":
            ``min(1, 2 min(#{d_j <= 0} + 1, #{d_j >= 0} + 1) / (n_resamples + 1))`` over the resampled
            differences d_j, i.e. about the smallest ``1 - confidence`` at which the interval excludes 0.
        replicates: (n_resamples,) float64 resampled differences, read-only.
        n_resamples, confidence, n_scenes, seed: as in :class:`SceneBootstrapResult`.
    """

    statistic: str
    estimate_a: float
    estimate_b: float
    difference: float
    interval: Interval
    p_value: float
    replicates: np.ndarray = field(repr=False)
    n_resamples: int
    confidence: float
    n_scenes: int
    seed: int | None


def scene_codes(groups: np.ndarray) -> tuple[np.ndarray, int]:
    """Integer scene codes 0 .. G - 1 (in sorted order of the ids) for (N,) scene ids of any dtype."""
    ids = as_vector(groups, "groups")
    if ids.shape[0] == 0:
        raise MetricInputError("groups must name the scene of at least one request; got N = 0")
    uniques, codes = np.unique(ids, return_inverse=True)
    return codes.reshape(-1).astype(np.intp), int(uniques.shape[0])


def iter_resample_counts(n_scenes: int, n_resamples: int, rng: np.random.Generator):
    """Yields (B, G) int64 arrays: how often each scene is drawn in each resample, in batches.

    Resample j draws ``rng.integers(0, G, size=G)``; a batch holds at most ``2**21 // G`` resamples.
    """
    batch = max(1, _BATCH_ELEMENTS // n_scenes)
    for first in range(0, n_resamples, batch):
        size = min(batch, n_resamples - first)
        counts = np.empty((size, n_scenes), dtype=np.int64)
        for row in counts:
            row[:] = np.bincount(rng.integers(0, n_scenes, size=n_scenes), minlength=n_scenes)
        yield counts


def scene_bootstrap(
    groups: np.ndarray,
    *,
    means: Mapping[str, np.ndarray] | None = None,
    r_auc_errors: Mapping[str, np.ndarray] | None = None,
    uncertainty: np.ndarray | None = None,
    n_resamples: int = 1000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
) -> SceneBootstrapResult:
    """Scene-bootstrap intervals of the means of per-request arrays and of R-AUCs under one U.

    Args:
        groups: (N,) scene id (any dtype) or integer group code of each request.
        means: name -> (N,) per-request values whose mean is wanted (e.g. the arrays of
            :func:`~benchmark.metrics.per_request_metrics`).
        r_auc_errors: name -> (N,) errors whose R-AUC under ``uncertainty`` is wanted (e.g. cnll).
        uncertainty: (N,) U, required with ``r_auc_errors``.
        n_resamples: number of scene resamples.
        confidence: interval coverage in (0, 1).
        seed: an integer seed (recorded in the result) or a ``numpy.random.Generator`` (consumed).

    Returns:
        A :class:`SceneBootstrapResult`; the same seed and inputs give the same result.

    Raises:
        MetricInputError: lengths differ, a value is not finite, ``r_auc_errors`` without ``uncertainty``,
            or a bad ``n_resamples``/``confidence``.
    """
    rng, recorded_seed = _generator(seed)
    _check_settings(n_resamples, confidence)
    codes, n_scenes = scene_codes(groups)
    n = codes.shape[0]
    mean_items = {name: as_finite_vector(v, f"means[{name!r}]", n) for name, v in (means or {}).items()}
    rauc_items = {name: as_finite_vector(v, f"r_auc_errors[{name!r}]", n) for name, v in (r_auc_errors or {}).items()}
    order = None
    if rauc_items:
        if uncertainty is None:
            raise MetricInputError("r_auc_errors needs the uncertainty it is ranked by")
        order = sort_uncertainty(as_finite_vector(uncertainty, "uncertainty", n))
    mean_reps, rauc_reps = _replicates(
        codes, n_scenes, rng, n_resamples, list(mean_items.values()),
        [(order, list(rauc_items.values()))] if rauc_items else [],
    )
    mean_out = {
        name: _estimate(float(np.mean(v)), mean_reps[i], confidence) for i, (name, v) in enumerate(mean_items.items())
    }
    rauc_out = {
        name: _estimate(r_auc(e, order=order), rauc_reps[0][i], confidence)
        for i, (name, e) in enumerate(rauc_items.items())
    }
    return SceneBootstrapResult(
        means=MappingProxyType(mean_out),
        r_auc=MappingProxyType(rauc_out),
        n_resamples=int(n_resamples),
        confidence=float(confidence),
        n_scenes=n_scenes,
        seed=recorded_seed,
    )


def paired_bootstrap(
    values_a: np.ndarray,
    values_b: np.ndarray,
    groups: np.ndarray,
    *,
    statistic: str = "mean",
    uncertainty_a: np.ndarray | None = None,
    uncertainty_b: np.ndarray | None = None,
    n_resamples: int = 1000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
) -> PairedBootstrapResult:
    """Difference a - b of a statistic between two submissions, both scored on the same scene resamples.

    Args:
        values_a, values_b: (N,) per-request values of submissions a and b, row i the same request.
        groups: (N,) scene id or group code of each request.
        statistic: ``"mean"`` (of the values) or ``"r_auc"`` (of the values as errors under each
            submission's own U).
        uncertainty_a: (N,) U of submission a; required for ``"r_auc"``.
        uncertainty_b: (N,) U of submission b; defaults to ``uncertainty_a``.
        n_resamples, confidence, seed: as in :func:`scene_bootstrap`.

    Returns:
        A :class:`PairedBootstrapResult` (its ``p_value`` is defined there). A submission compared with
        itself gives difference 0, interval [0, 0] and p-value 1.

    Raises:
        MetricInputError: unknown statistic, lengths differ, a missing U, a bad setting.
    """
    if statistic not in ("mean", "r_auc"):
        raise MetricInputError(f"statistic must be 'mean' or 'r_auc'; got {statistic!r}")
    rng, recorded_seed = _generator(seed)
    _check_settings(n_resamples, confidence)
    codes, n_scenes = scene_codes(groups)
    n = codes.shape[0]
    a = as_finite_vector(values_a, "values_a", n)
    b = as_finite_vector(values_b, "values_b", n)
    if statistic == "mean":
        reps, _ = _replicates(codes, n_scenes, rng, n_resamples, [a, b], [])
        est_a, est_b = float(np.mean(a)), float(np.mean(b))
    else:
        if uncertainty_a is None:
            raise MetricInputError("statistic 'r_auc' needs uncertainty_a (and uncertainty_b if it differs)")
        order_a = sort_uncertainty(as_finite_vector(uncertainty_a, "uncertainty_a", n))
        order_b = order_a if uncertainty_b is None else sort_uncertainty(as_finite_vector(uncertainty_b, "uncertainty_b", n))
        _, per_order = _replicates(codes, n_scenes, rng, n_resamples, [], [(order_a, [a]), (order_b, [b])])
        reps = np.vstack([per_order[0][0], per_order[1][0]])
        est_a, est_b = r_auc(a, order=order_a), r_auc(b, order=order_b)
    diffs = reps[0] - reps[1]
    diffs.flags.writeable = False
    at_most, at_least = int(np.sum(diffs <= 0)), int(np.sum(diffs >= 0))
    p_value = min(1.0, 2.0 * (min(at_most, at_least) + 1) / (n_resamples + 1))
    return PairedBootstrapResult(
        statistic=statistic,
        estimate_a=est_a,
        estimate_b=est_b,
        difference=est_a - est_b,
        interval=_percentile_interval(diffs, confidence),
        p_value=p_value,
        replicates=diffs,
        n_resamples=int(n_resamples),
        confidence=float(confidence),
        n_scenes=n_scenes,
        seed=recorded_seed,
    )


def _replicates(
    codes: np.ndarray,
    n_scenes: int,
    rng: np.random.Generator,
    n_resamples: int,
    mean_values: Sequence[np.ndarray],
    rauc_specs: Sequence[tuple[UncertaintyOrder, Sequence[np.ndarray]]],
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Statistics on every resample: (len(mean_values), B) means, and per spec (len(errors), B) R-AUCs.

    Everything linear in the scene counts (sums, request counts, and the R-AUC terms ``sum e c`` and
    ``sum e c^2``) is one matrix product per batch of resamples; only the rank term of an R-AUC walks the
    N requests of each resample.
    """
    def per_scene(values: Sequence[np.ndarray]) -> np.ndarray:  # (G, len(values)) sums over each scene
        return np.column_stack([np.bincount(codes, weights=v, minlength=n_scenes) for v in values])

    scene_size = np.bincount(codes, minlength=n_scenes).astype(np.float64)
    scene_sums = np.column_stack([per_scene(mean_values), scene_size]) if mean_values else scene_size[:, None]
    specs = [(counts_layout(order, errors, codes, n_scenes), per_scene(errors)) for order, errors in rauc_specs]
    mean_reps = np.empty((len(mean_values), n_resamples))
    rauc_reps = [np.empty((len(errors), n_resamples)) for _, errors in rauc_specs]
    done = 0
    for counts in iter_resample_counts(n_scenes, n_resamples, rng):
        weights = counts.astype(np.float64)  # (B, G)
        stop = done + weights.shape[0]
        if mean_values:
            sums = weights @ scene_sums  # (B, m + 1): resampled sums, then request counts
            mean_reps[:, done:stop] = (sums[:, :-1] / sums[:, -1:]).T
        for (layout, errors_per_scene), out in zip(specs, rauc_reps):
            sum_ec = weights @ errors_per_scene  # (B, m)
            sum_ec2 = (weights * weights) @ errors_per_scene
            for j, row in enumerate(weights):
                out[:, done + j] = r_auc_of_counts(layout, row, sum_ec=sum_ec[j], sum_ec2=sum_ec2[j])
        done = stop
    for arr in (mean_reps, *rauc_reps):
        arr.flags.writeable = False
    return mean_reps, rauc_reps


def _percentile_interval(replicates: np.ndarray, confidence: float) -> Interval:
    low, high = np.quantile(replicates, [(1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0])
    return Interval(float(low), float(high))


def _estimate(observed: float, replicates: np.ndarray, confidence: float) -> BootstrapEstimate:
    std = float(np.std(replicates, ddof=1)) if replicates.shape[0] > 1 else float("nan")
    return BootstrapEstimate(observed, _percentile_interval(replicates, confidence), std, replicates)


def _generator(seed: int | np.random.Generator) -> tuple[np.random.Generator, int | None]:
    if isinstance(seed, np.random.Generator):
        return seed, None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise MetricInputError(f"seed must be an int or a numpy.random.Generator; got {type(seed).__name__}")
    return np.random.default_rng(int(seed)), int(seed)


def _check_settings(n_resamples: int, confidence: float) -> None:
    if not isinstance(n_resamples, (int, np.integer)) or n_resamples < 1:
        raise MetricInputError(f"n_resamples must be a positive integer; got {n_resamples!r}")
    if not 0.0 < confidence < 1.0:
        raise MetricInputError(f"confidence must lie strictly between 0 and 1; got {confidence!r}")
