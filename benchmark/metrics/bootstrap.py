"""Confidence intervals and paired comparisons by resampling scenes (an extension to the Shifts scorer).

Requests of one scene share the road, the weather and often each other's futures, so they are not
independent; resampling requests would understate the uncertainty of every aggregate. Here a resample
draws the G scenes uniformly with replacement (resample j: ``rng.integers(0, G, size=G)``, the j-th such
call on the generator) and keeps every request of a drawn scene, as many times as the scene was drawn.

Each resample is scored exactly, without building the duplicated arrays: with c_s the times scene s was
drawn, a mean is ``sum_s c_s X_s / sum_s c_s n_s`` (X_s, n_s: the scene's sum and request count, one
matrix product for all resamples of a batch), and an R-AUC is the multiplicity form of
:mod:`benchmark.metrics.multiplicity` over one shared sort of U, several resamples at a time.

Intervals are percentile intervals: the ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles of
the replicates (``numpy.quantile``, linear interpolation).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from benchmark.metrics._checks import MetricInputError, as_finite_vector
from benchmark.metrics.fbeta import f_beta_retention
from benchmark.metrics.multiplicity import CountScores, CountsLayout, counts_layout
from benchmark.metrics.ood import ood_roc_auc
from benchmark.metrics.ranking import UncertaintyOrder, sort_uncertainty
from benchmark.metrics.resampling import replicates, scene_codes
from benchmark.metrics.retention import r_auc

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
    """Intervals of several means, R-AUCs, F-beta AUCs and the OOD ROC-AUC from the same scene resamples.

    Attributes:
        means: name -> estimate of the mean of that per-request array.
        r_auc: name -> estimate of the R-AUC of that error array under the shared U.
        n_resamples: number of resamples.
        confidence: coverage of every interval, e.g. 0.95.
        n_scenes: number of distinct scenes G.
        seed: the integer seed, or None when a Generator was passed in.
        f_auc: name -> estimate of the F-beta AUC (official order) of that error array under U; its
            replicates are NaN where a resample has no acceptable request, and its interval and standard
            error are those of the defined replicates (NaN when none is).
        ood_roc_auc: the ROC-AUC of U for is_ood, replicates and interval as for ``f_auc``; None unless
            asked for.
    """

    means: Mapping[str, BootstrapEstimate]
    r_auc: Mapping[str, BootstrapEstimate]
    n_resamples: int
    confidence: float
    n_scenes: int
    seed: int | None
    f_auc: Mapping[str, BootstrapEstimate] = field(default_factory=lambda: MappingProxyType({}))
    ood_roc_auc: BootstrapEstimate | None = None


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


def scene_bootstrap(
    groups: np.ndarray,
    *,
    means: Mapping[str, np.ndarray] | None = None,
    r_auc_errors: Mapping[str, np.ndarray] | None = None,
    uncertainty: np.ndarray | None = None,
    f_auc_errors: Mapping[str, np.ndarray] | None = None,
    f_threshold: float = 1.0,
    f_beta: float = 1.0,
    is_ood: np.ndarray | None = None,
    n_resamples: int = 1000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
    workers: int = 1,
    order: UncertaintyOrder | None = None,
) -> SceneBootstrapResult:
    """Scene-bootstrap intervals of means, and of R-AUCs, F-beta AUCs and the OOD ROC-AUC under one U.

    Args:
        groups: (N,) scene id (any dtype) or integer group code of each request.
        means: name -> (N,) per-request values whose mean is wanted (e.g. the arrays of
            :func:`~benchmark.metrics.per_request_metrics`).
        r_auc_errors: name -> (N,) errors whose R-AUC under ``uncertainty`` is wanted (e.g. cnll).
        uncertainty: (N,) U, required with ``r_auc_errors``, ``f_auc_errors`` or ``is_ood``.
        f_auc_errors: name -> (N,) errors whose F-beta AUC under ``uncertainty`` is wanted
            (:func:`~benchmark.metrics.f_beta_retention`, the official order); ``f_beta ** 2`` must be
            an integer.
        f_threshold, f_beta: F-beta's acceptable error and beta.
        is_ood: (N,) bool: the ROC-AUC of ``uncertainty`` for it is wanted.
        n_resamples: number of scene resamples.
        confidence: interval coverage in (0, 1).
        seed: an integer seed (recorded in the result) or a ``numpy.random.Generator`` (consumed).
        workers: threads sharing the resamples of the R-AUCs, F-beta AUCs and ROC-AUC; the result does not
            depend on it.
        order: :func:`~benchmark.metrics.sort_uncertainty` of ``uncertainty`` when the caller has it (the
            observed R-AUCs and ROC-AUC use it instead of sorting U again).

    Returns:
        A :class:`SceneBootstrapResult`; the same seed and inputs give the same result.

    Raises:
        MetricInputError: nothing to bootstrap, lengths differ, a value is not finite, ``r_auc_errors``
            without ``uncertainty``, or a bad ``n_resamples``/``confidence``/``workers``.
    """
    rng, recorded_seed = _generator(seed)
    _check_settings(n_resamples, confidence, workers)
    codes, n_scenes = scene_codes(groups)
    n = codes.shape[0]
    mean_items = {name: as_finite_vector(v, f"means[{name!r}]", n) for name, v in (means or {}).items()}
    rauc_items = {name: as_finite_vector(v, f"r_auc_errors[{name!r}]", n) for name, v in (r_auc_errors or {}).items()}
    f_items = {name: as_finite_vector(v, f"f_auc_errors[{name!r}]", n) for name, v in (f_auc_errors or {}).items()}
    if not mean_items and not rauc_items and not f_items and is_ood is None:
        raise MetricInputError("nothing to bootstrap: pass means and/or r_auc_errors")
    u, layouts = None, []
    if rauc_items or f_items or is_ood is not None:
        if uncertainty is None:
            what = "r_auc_errors" if rauc_items else "f_auc_errors" if f_items else "is_ood"
            raise MetricInputError(f"{what} needs the uncertainty it is ranked by")
        u = as_finite_vector(uncertainty, "uncertainty", n)
        layouts = _layouts(u, codes, n_scenes, list(rauc_items.values()), list(f_items.values()), is_ood,
                           f_threshold, f_beta)
    mean_reps, scores = replicates(codes, n_scenes, rng, n_resamples, list(mean_items.values()), layouts, workers)
    mean_out = {
        name: _estimate(float(np.mean(v)), mean_reps[i], confidence) for i, (name, v) in enumerate(mean_items.items())
    }
    rauc_out, f_out, ood_out = _ranked_estimates(u, rauc_items, f_items, is_ood, scores, f_threshold, f_beta,
                                                 confidence, order)
    return SceneBootstrapResult(
        means=MappingProxyType(mean_out),
        r_auc=MappingProxyType(rauc_out),
        n_resamples=int(n_resamples),
        confidence=float(confidence),
        n_scenes=n_scenes,
        seed=recorded_seed,
        f_auc=MappingProxyType(f_out),
        ood_roc_auc=ood_out,
    )


def _ranked_estimates(
    u: np.ndarray | None,
    rauc_items: dict[str, np.ndarray],
    f_items: dict[str, np.ndarray],
    is_ood: np.ndarray | None,
    scores: list[CountScores],
    f_threshold: float,
    f_beta: float,
    confidence: float,
    order: UncertaintyOrder | None = None,
) -> tuple[dict[str, BootstrapEstimate], dict[str, BootstrapEstimate], BootstrapEstimate | None]:
    """The observed R-AUCs, F-beta AUCs and OOD ROC-AUC under U with their replicates from ``scores`` (one
    per layout of :func:`_layouts`): ``(r_auc, f_auc, ood_roc_auc)`` as in :class:`SceneBootstrapResult`;
    ``order`` is the sort of U when the caller has it."""
    if order is None and (rauc_items or is_ood is not None):
        order = sort_uncertainty(u)
    rauc_out = {
        name: _estimate(r_auc(e, order=order), scores[0].r_auc[i], confidence)
        for i, (name, e) in enumerate(rauc_items.items())
    }
    f_out = {
        name: _defined_estimate(f_beta_retention(e, u, threshold=f_threshold, beta=f_beta).f_auc, score.f_auc,
                                confidence)
        for (name, e), score in zip(f_items.items(), scores, strict=False)
    }
    ood_out = None
    if is_ood is not None:
        ood_out = _defined_estimate(ood_roc_auc(u, is_ood, order=order), scores[0].roc_auc, confidence)
    return rauc_out, f_out, ood_out


def _layouts(u: np.ndarray, codes: np.ndarray, n_scenes: int, r_auc_errors: list[np.ndarray],
             f_errors: list[np.ndarray], is_ood: np.ndarray | None, f_threshold: float,
             f_beta: float) -> list[CountsLayout]:
    """The multiplicity layouts of the statistics under U: the first holds every R-AUC array, the OOD
    ROC-AUC and the first F-beta array; each further F-beta array has a layout of its own."""
    f_arrays = f_errors or [None]
    layouts = [counts_layout(u, codes, n_scenes, errors=r_auc_errors, is_ood=is_ood, f_errors=f_arrays[0],
                             f_threshold=f_threshold, f_beta=f_beta)]
    layouts += [counts_layout(u, codes, n_scenes, f_errors=f, f_threshold=f_threshold, f_beta=f_beta)
                for f in f_arrays[1:]]
    return layouts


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
    workers: int = 1,
) -> PairedBootstrapResult:
    """Difference a - b of a statistic between two submissions, both scored on the same scene resamples.

    Args:
        values_a, values_b: (N,) per-request values of submissions a and b, row i the same request.
        groups: (N,) scene id or group code of each request.
        statistic: ``"mean"`` (of the values) or ``"r_auc"`` (of the values as errors under each
            submission's own U).
        uncertainty_a: (N,) U of submission a; required for ``"r_auc"``.
        uncertainty_b: (N,) U of submission b; defaults to ``uncertainty_a``.
        n_resamples, confidence, seed, workers: as in :func:`scene_bootstrap`.

    Returns:
        A :class:`PairedBootstrapResult` (its ``p_value`` is defined there). A submission compared with
        itself gives difference 0, interval [0, 0] and p-value 1.

    Raises:
        MetricInputError: unknown statistic, lengths differ, a missing U, a bad setting.
    """
    if statistic not in ("mean", "r_auc"):
        raise MetricInputError(f"statistic must be 'mean' or 'r_auc'; got {statistic!r}")
    rng, recorded_seed = _generator(seed)
    _check_settings(n_resamples, confidence, workers)
    codes, n_scenes = scene_codes(groups)
    n = codes.shape[0]
    a = as_finite_vector(values_a, "values_a", n)
    b = as_finite_vector(values_b, "values_b", n)
    if statistic == "mean":
        reps, _ = replicates(codes, n_scenes, rng, n_resamples, [a, b], [], workers)
        est_a, est_b = float(np.mean(a)), float(np.mean(b))
    else:
        if uncertainty_a is None:
            raise MetricInputError("statistic 'r_auc' needs uncertainty_a (and uncertainty_b if it differs)")
        u_a = as_finite_vector(uncertainty_a, "uncertainty_a", n)
        u_b = u_a if uncertainty_b is None else as_finite_vector(uncertainty_b, "uncertainty_b", n)
        layouts = [counts_layout(u_a, codes, n_scenes, errors=[a]), counts_layout(u_b, codes, n_scenes, errors=[b])]
        _, scores = replicates(codes, n_scenes, rng, n_resamples, [], layouts, workers)
        reps = np.vstack([scores[0].r_auc[0], scores[1].r_auc[0]])
        est_a, est_b = r_auc(a, u_a), r_auc(b, u_b)
    return paired_result(statistic, est_a, est_b, reps[0], reps[1], confidence=confidence, n_scenes=n_scenes,
                         seed=recorded_seed)


def paired_result(statistic: str, estimate_a: float, estimate_b: float, replicates_a: np.ndarray,
                  replicates_b: np.ndarray, *, confidence: float, n_scenes: int,
                  seed: int | None) -> PairedBootstrapResult:
    """The paired comparison of two statistics' replicates on the same resamples (as :func:`paired_bootstrap`).

    Args:
        statistic: ``"mean"`` or ``"r_auc"`` (recorded).
        estimate_a, estimate_b: the statistic of submissions a and b on the observed requests.
        replicates_a, replicates_b: (n_resamples,) the statistic of each on the same scene resamples.
        confidence, n_scenes, seed: as in :class:`PairedBootstrapResult`.
    """
    diffs = np.asarray(replicates_a, dtype=np.float64) - np.asarray(replicates_b, dtype=np.float64)
    diffs.flags.writeable = False
    n_resamples = diffs.shape[0]
    at_most, at_least = int(np.sum(diffs <= 0)), int(np.sum(diffs >= 0))
    p_value = min(1.0, 2.0 * (min(at_most, at_least) + 1) / (n_resamples + 1))
    return PairedBootstrapResult(
        statistic=statistic,
        estimate_a=estimate_a,
        estimate_b=estimate_b,
        difference=estimate_a - estimate_b,
        interval=_percentile_interval(diffs, confidence),
        p_value=p_value,
        replicates=diffs,
        n_resamples=int(n_resamples),
        confidence=float(confidence),
        n_scenes=n_scenes,
        seed=seed,
    )


def _percentile_interval(replicates: np.ndarray, confidence: float) -> Interval:
    low, high = np.quantile(replicates, [(1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0])
    return Interval(float(low), float(high))


def _estimate(observed: float, replicates: np.ndarray, confidence: float) -> BootstrapEstimate:
    std = float(np.std(replicates, ddof=1)) if replicates.shape[0] > 1 else float("nan")
    return BootstrapEstimate(observed, _percentile_interval(replicates, confidence), std, replicates)


def finite_percentile_interval(replicates: np.ndarray, confidence: float) -> Interval:
    """The percentile interval of the finite replicates (a statistic undefined on some resamples); NaN ends
    when none is finite."""
    finite = replicates[np.isfinite(replicates)]
    if finite.size == 0:
        return Interval(float("nan"), float("nan"))
    return _percentile_interval(finite, confidence)


def _defined_estimate(observed: float, replicates: np.ndarray, confidence: float) -> BootstrapEstimate:
    finite = replicates[np.isfinite(replicates)]
    std = float(np.std(finite, ddof=1)) if finite.shape[0] > 1 else float("nan")
    return BootstrapEstimate(observed, finite_percentile_interval(replicates, confidence), std, replicates)


def _generator(seed: int | np.random.Generator) -> tuple[np.random.Generator, int | None]:
    if isinstance(seed, np.random.Generator):
        return seed, None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise MetricInputError(f"seed must be an int or a numpy.random.Generator; got {type(seed).__name__}")
    return np.random.default_rng(int(seed)), int(seed)


def _check_settings(n_resamples: int, confidence: float, workers: int) -> None:
    for name, value in (("n_resamples", n_resamples), ("workers", workers)):
        if not isinstance(value, (int, np.integer)) or value < 1:
            raise MetricInputError(f"{name} must be a positive integer; got {value!r}")
    if not 0.0 < confidence < 1.0:
        raise MetricInputError(f"confidence must lie strictly between 0 and 1; got {confidence!r}")
