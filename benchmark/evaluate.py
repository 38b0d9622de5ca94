"""Scoring a submission against ground truth: per-request metrics, then aggregates per subset.

:func:`evaluate` joins the two by request key ``(scene_id, track_id)`` (every ground-truth key exactly
once, nothing else), computes every per-request metric of :mod:`benchmark.metrics`, and aggregates each
on the full set and on its in-distribution and shifted subsets (``is_ood`` of the ground truth, each
subset scored on its own requests alone):

- ``mean``; ``r_auc``, ``r_auc_random``, ``r_auc_optimal`` and ``prr`` of the retention curve by the
  submitted uncertainty (lower-is-better metrics only: log-likelihood has none);
- ``ci95``: the scene-bootstrap interval of the mean (scenes resampled with replacement, their requests
  kept together, at ``confidence``, 0.95 by default), and ``r_auc_ci95`` for the metrics in
  ``EvaluationConfig.r_auc_intervals`` (cNLL by default);
- ``f_auc`` and ``f95`` (F-beta retention, Shifts order among equal U) for ``f_metrics``, and
  ``f_auc_ci95`` for those in ``EvaluationConfig.f_auc_intervals`` (none by default);
- on the full set, the ROC-AUC of uncertainty for detecting shifted requests (``ood_roc_auc_ci95``
  with ``EvaluationConfig.ood_interval``);
- the subset-level extensions of :mod:`benchmark.subset_figures` (Waymo mAP and soft mAP, the ECE of the
  mode weights with its reliability diagram, Spearman of U with cNLL and minADE, OOD PR-AUC).

A value that is undefined (an empty subset, F-beta with nothing acceptable, ROC-AUC with one class)
is None, and JSON null, never a number.

JSON document (``EvaluationResult.to_json_dict()``), stable core::

    schema_version, package_version, git_commit, python, seed, config{...},
    submission{source, n, num_modes, metadata, weight_normalization}, ground_truth{source, n},
    warnings[...],
    subsets.{full,in_distribution,shifted}.{n, n_scenes, ood_roc_auc,
        metrics.<name>.{mean, r_auc, r_auc_random, r_auc_optimal, prr, ci95{low, high}, lower_is_better},
        set_metrics.<name>.{value, lower_is_better, buckets?, bins?, chance?}}

with ``<name>`` one of min_ade, min_fde, avg_ade, avg_fde, top1_ade, top1_fde, weighted_ade,
weighted_fde, cnll (official), log_likelihood, and the extensions under their own names (miss_rate_2m,
brier_min_fde, min_ade_1s .. min_fde_5s, waymo_miss_rate_3s, waymo_miss_rate_5s, energy_score, mode_brier);
``set_metrics`` names waymo_map_3s, waymo_soft_map_3s, waymo_map_5s, waymo_soft_map_5s, mode_ece,
spearman_u_cnll, spearman_u_min_ade and, on the full set, ood_pr_auc (all extensions); ``r_auc_ci95``, ``f_auc``, ``f95``, ``f_auc_ci95`` and
``ood_roc_auc_ci95`` where computed, and
``breakdown.<tag>.<value>.{n, n_shifted, metrics.<name>.{mean, r_auc}}`` when the ground truth has tags
(extension).

The typed records and their JSON form are defined in :mod:`benchmark.results` and importable from here.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from benchmark import metrics
from benchmark.errors import BenchmarkError, InvalidInputError
from benchmark.formats import GroundTruth, Submission, load_ground_truth, load_submission
from benchmark.formats.keys import ProblemList, match_keys
from benchmark.formats.validate import constant_uncertainty
from benchmark.json_values import json_number
from benchmark.provenance import provenance
from benchmark.results import (
    CORE_METRICS,
    DISPLACEMENT_METRICS,
    SUBSETS,
    EvaluationConfig,
    EvaluationResult,
    MetricSummary,
    SetMetric,
    SubsetResult,
    check_output_path,
    subset_masks,
)
from benchmark.subset_figures import SPEARMAN_METRICS, FigureInputs, figure_inputs, set_metric_names, subset_figures

__all__ = [
    "CORE_METRICS",
    "DISPLACEMENT_METRICS",
    "SUBSETS",
    "EvaluationConfig",
    "EvaluationResult",
    "MetricSummary",
    "SetMetric",
    "SubsetResult",
    "check_output_path",
    "evaluate",
    "evaluate_files",
]

def evaluate_files(
    submission: str | os.PathLike[str],
    ground_truth: str | os.PathLike[str],
    *,
    normalize_weights: str | None = None,
    **options: Any,
) -> EvaluationResult:
    """Load both files (the submission checked against the ground truth in one pass) and evaluate.

    Args:
        submission, ground_truth: ``.npz`` or ``.pb`` files.
        normalize_weights: opt-in weight rule (see :func:`benchmark.formats.load_submission`).
        **options: keyword arguments of :func:`evaluate`.

    Raises:
        UnreadableFileError, InvalidInputError: a file cannot be read or is invalid.
    """
    gt = load_ground_truth(ground_truth)
    sub = load_submission(submission, normalize_weights=normalize_weights, ground_truth=gt)
    return evaluate(sub, gt, **options)


def _loaded(submission: Any, ground_truth: Any) -> tuple[Submission, GroundTruth]:
    """The two inputs of :func:`evaluate`, each read from its file when a path was given."""
    if isinstance(ground_truth, (str, os.PathLike)):
        ground_truth = load_ground_truth(ground_truth)
    if isinstance(submission, (str, os.PathLike)):
        submission = load_submission(submission, ground_truth=ground_truth)
    for value, name, kind, loader in ((submission, "submission", Submission, "load_submission"),
                                      (ground_truth, "ground_truth", GroundTruth, "load_ground_truth")):
        if not isinstance(value, kind):
            raise BenchmarkError(f"{name} must be a {kind.__name__} (benchmark.formats.{loader}) or the path of "
                                 f"its file; got {type(value).__name__}")
    return submission, ground_truth


def evaluate(
    submission: Submission | str | os.PathLike[str],
    ground_truth: GroundTruth | str | os.PathLike[str],
    *,
    n_resamples: int = 1000,
    seed: int = 0,
    confidence: float = 0.95,
    f_threshold: float = 1.0,
    f_beta: float = 1.0,
    f_metrics: tuple[str, ...] = DISPLACEMENT_METRICS,
    r_auc_intervals: tuple[str, ...] = ("cnll",),
    chunk_size: int = 8192,
    workers: int = 1,
    f_auc_intervals: tuple[str, ...] = (),
    ood_interval: bool = False,
) -> EvaluationResult:
    """Score a validated submission against ground truth.

    Args:
        submission: a validated :class:`Submission` (rows in any order;
            :func:`benchmark.formats.load_submission` reads one), or its ``.npz``/``.pb`` file.
        ground_truth: the :class:`GroundTruth` (:func:`benchmark.formats.load_ground_truth`), or its file;
            its ``is_ood`` defines the subsets.
        n_resamples, seed, confidence: the scene bootstrap (``n_resamples=0``: no intervals).
        f_threshold, f_beta, f_metrics: F-beta retention settings (metres; F1 at 1 m by default).
        r_auc_intervals: metrics whose R-AUC gets a bootstrap interval too.
        chunk_size: requests per chunk of the per-request metrics.
        workers: threads for the per-request metrics (results do not depend on it).
        f_auc_intervals: metrics of ``f_metrics`` whose F-beta AUC gets a bootstrap interval too.
        ood_interval: whether the OOD ROC-AUC gets a bootstrap interval.

    Returns:
        An :class:`EvaluationResult`.

    Raises:
        UnreadableFileError, InvalidInputError: a file given cannot be read or is invalid; the submission's
            keys are not exactly the ground truth's (every key listed).
        BenchmarkError: an option is out of range, or an input is neither a loaded object nor a path.
    """
    submission, ground_truth = _loaded(submission, ground_truth)
    config = EvaluationConfig(
        n_resamples, seed, confidence, f_threshold, f_beta, tuple(f_metrics), tuple(r_auc_intervals), chunk_size,
        workers, submission.weight_normalization, tuple(f_auc_intervals), bool(ood_interval),
    )
    _check_config(config)
    values, uncertainty, inputs, hit = _per_request_values(submission, ground_truth, chunk_size, workers)
    scenes, _ = metrics.scene_codes(ground_truth.scene_id)  # sorted order of the ids, as every resample codes them
    is_ood = np.asarray(ground_truth.is_ood, dtype=bool)

    subsets = {
        name: _subset(name, mask, values, uncertainty, scenes, is_ood, config, inputs)
        for name, mask in subset_masks(is_ood).items()
    }
    per_request = pd.DataFrame(
        {"is_ood": is_ood, "uncertainty": uncertainty, **values, "hit_mode": hit,
         "waymo_trajectory_type": pd.Categorical.from_codes(inputs.trajectory_type, metrics.TRAJECTORY_TYPES)}
        | {f"tag_{tag}": np.asarray(column) for tag, column in ground_truth.tags.items()},
        index=pd.MultiIndex.from_arrays([ground_truth.scene_id, ground_truth.track_id], names=["scene_id", "track_id"]),
    )
    breakdown = _breakdown(ground_truth.tags, values, uncertainty, is_ood) if ground_truth.tags else None
    warning = constant_uncertainty(submission.uncertainty, submission.source)
    warnings = (warning.message,) if warning else ()
    return EvaluationResult(
        subsets=subsets,
        per_request=per_request,
        breakdown=breakdown,
        config=config,
        provenance=provenance(),
        submission_source=submission.source,
        ground_truth_source=ground_truth.source,
        submission_metadata=dict(submission.metadata),
        num_modes=submission.num_modes,
        warnings=warnings,
        metric_names=tuple(values),
    )


def _per_request_values(submission: Submission, ground_truth: GroundTruth, chunk_size: int, workers: int
                        ) -> tuple[dict[str, np.ndarray], np.ndarray, FigureInputs, np.ndarray]:
    """The per-request metrics (name -> (N,)), the (N,) float64 uncertainty, the inputs of the subset figures
    and the (N,) hit modes, all in ground-truth row order."""
    sub_row = _rows_for_ground_truth(submission, ground_truth)
    identity = bool(np.array_equal(sub_row, np.arange(sub_row.size)))
    if identity:
        truth = ground_truth.trajectory
    else:  # the ground truth in submission order
        gt_row = np.empty_like(sub_row)
        gt_row[sub_row] = np.arange(sub_row.size)
        truth = ground_truth.trajectory[gt_row]
    mask = None if submission.mode_mask.all() else submission.mode_mask
    scores = metrics.score_requests(submission.trajectories, submission.weights, truth, mask,
                                    chunk_size=chunk_size, workers=workers)
    reorder = (lambda v: v) if identity else (lambda v: v[sub_row])  # noqa: E731
    values = {name: reorder(v) for name, v in scores.values.items()}
    hit = reorder(scores.hit_mode)
    inputs = figure_inputs(reorder(submission.weights), None if mask is None else reorder(mask), hit,
                           {h: reorder(m) for h, m in scores.waymo_matches.items()}, ground_truth.trajectory)
    return values, submission.uncertainty[sub_row].astype(np.float64), inputs, hit


def _check_config(config: EvaluationConfig) -> None:
    problems = []
    if config.n_resamples < 0:
        problems.append(f"n_resamples must be >= 0; got {config.n_resamples}")
    if not 0 < config.confidence < 1:
        problems.append(f"confidence must be in (0, 1); got {config.confidence}")
    for name in (*config.f_metrics, *config.r_auc_intervals):
        if name not in metrics.LOWER_IS_BETTER or not metrics.LOWER_IS_BETTER[name]:
            choices = ", ".join(CORE_METRICS)
            problems.append(f"{name!r} is not a lower-is-better per-request metric; choose from {choices}")
    for name in config.f_auc_intervals:
        if name not in config.f_metrics:
            problems.append(f"f_auc_intervals names {name!r}, which is not in f_metrics {list(config.f_metrics)}")
    if config.f_auc_intervals and config.f_beta**2 != round(config.f_beta**2):
        problems.append(f"f_auc_intervals need an f_beta whose square is an integer; got {config.f_beta}")
    if problems:
        raise BenchmarkError("; ".join(problems))


def _rows_for_ground_truth(submission: Submission, ground_truth: GroundTruth) -> np.ndarray:
    """(N,) submission row of each ground-truth request; every mismatch raises, each listed."""
    found = ProblemList()
    scene, track = submission.scene_id, submission.track_id
    row = match_keys(scene, track, ground_truth, lambda i: (str(scene[i]), int(track[i])), found)
    if submission.n != ground_truth.n and not found.problems:
        found.array("duplicate_key", f"submission has {submission.n} requests for {ground_truth.n} ground-truth keys")
    if found.problems:
        raise InvalidInputError(submission.source, found.problems)
    return row


def _subset(name, mask, values, uncertainty, scenes, is_ood, config, inputs) -> SubsetResult:
    """Aggregates of every metric over the requests selected by ``mask`` (scored on them alone)."""
    n = int(mask.sum())
    if n == 0:
        empty = {m: MetricSummary(None, None, None, None, None, None, metrics.LOWER_IS_BETTER[m]) for m in values}
        figures = {m: SetMetric(None, lower) for m, lower in set_metric_names(tuple(inputs.map_samples)).items()
                   if m != "ood_pr_auc" or name == "full"}
        return SubsetResult(name, 0, 0, empty, None, set_metrics=figures)
    u = uncertainty[mask]
    sub_values = {m: v[mask] for m, v in values.items()}
    scene_index, n_scenes = metrics.scene_codes(scenes[mask])
    order = metrics.sort_uncertainty(u)
    errors = {m: v for m, v in sub_values.items() if metrics.LOWER_IS_BETTER[m]}
    r_aucs = metrics.r_auc_many(errors, order=order)
    with_ood = name == "full" and 0 < is_ood.sum() < is_ood.size
    boot = _bootstrap(sub_values, u, order, scene_index, is_ood[mask] if with_ood and config.ood_interval else None,
                      config)
    intervals = _intervals(boot)
    retention = metrics.official_retention_order(u) if config.f_metrics else None  # shared by every F-beta
    own = {m: metrics.sort_uncertainty(sub_values[m]) for m in SPEARMAN_METRICS}  # optimal R-AUC and Spearman
    summaries = {}
    for m, v in sub_values.items():
        lower = metrics.LOWER_IS_BETTER[m]
        f_auc = f95 = None
        if m in config.f_metrics:
            f = metrics.f_beta_retention(v, u, threshold=config.f_threshold, beta=config.f_beta,
                                         retention_order=retention)
            f_auc, f95 = json_number(f.f_auc), json_number(f.f95)
        random = optimal = None
        if lower:  # each computed once: the PRR is made of these and of the R-AUC
            random = metrics.r_auc_random(v)
            optimal = metrics.r_auc(v, order=own[m]) if m in own else metrics.r_auc_optimal(v)
        summaries[m] = MetricSummary(
            mean=json_number(v.mean()),
            r_auc=json_number(r_aucs[m]) if lower else None,
            r_auc_random=json_number(random) if lower else None,
            r_auc_optimal=json_number(optimal) if lower else None,
            prr=json_number(metrics.prr_of(r_aucs[m], random, optimal)) if lower else None,
            ci95=intervals.get((m, "mean")),
            lower_is_better=lower,
            r_auc_ci95=intervals.get((m, "r_auc")),
            f_auc=f_auc,
            f95=f95,
            f_auc_ci95=intervals.get((m, "f_auc")),
        )
    ood = json_number(metrics.ood_roc_auc(u, is_ood[mask], order=order)) if with_ood else None
    figures = subset_figures(inputs, mask, sub_values, u, order, is_ood[mask] if with_ood else None, own)
    if name == "full" and not with_ood:
        figures["ood_pr_auc"] = SetMetric(None, False)
    return SubsetResult(name, n, n_scenes, summaries, ood, intervals.get(("", "ood_roc_auc")), boot, figures)


def _bootstrap(values, u, order, scene_index, is_ood, config) -> metrics.SceneBootstrapResult | None:
    """The scene bootstrap of every mean and of the configured R-AUCs, F-beta AUCs and OOD ROC-AUC."""
    if config.n_resamples == 0:
        return None
    return metrics.scene_bootstrap(
        scene_index,
        means=values,
        r_auc_errors={m: values[m] for m in config.r_auc_intervals},
        uncertainty=u,
        f_auc_errors={m: values[m] for m in config.f_auc_intervals},
        f_threshold=config.f_threshold,
        f_beta=config.f_beta,
        is_ood=is_ood,
        n_resamples=config.n_resamples,
        confidence=config.confidence,
        seed=config.seed,
        order=order,
    )


def _intervals(result: metrics.SceneBootstrapResult | None) -> dict[tuple[str, str], metrics.Interval]:
    """The bootstrap's intervals keyed (metric, statistic); the OOD ROC-AUC's under ("", "ood_roc_auc")."""
    if result is None:
        return {}
    intervals = {(m, "mean"): e.interval for m, e in result.means.items()}
    intervals.update({(m, "r_auc"): e.interval for m, e in result.r_auc.items()})
    intervals.update({(m, "f_auc"): e.interval for m, e in result.f_auc.items()})
    if result.ood_roc_auc is not None:
        intervals["", "ood_roc_auc"] = result.ood_roc_auc.interval
    return intervals


def _breakdown(tags: Mapping[str, np.ndarray], values, uncertainty, is_ood) -> pd.DataFrame:
    """n, n_shifted, mean and R-AUC of each core metric for every tag value (trajectory tags: where True)."""
    rows = []
    for tag, column in sorted(tags.items()):
        column = np.asarray(column)
        groups = [(True, column)] if column.dtype.kind == "b" else [(v, column == v) for v in np.unique(column)]
        for value, mask in groups:
            if not mask.any():
                continue
            order = metrics.sort_uncertainty(uncertainty[mask])
            r_aucs = metrics.r_auc_many({m: values[m][mask] for m in CORE_METRICS}, order=order)
            row = {"tag": tag, "value": value, "n": int(mask.sum()), "n_shifted": int(is_ood[mask].sum())}
            for m in CORE_METRICS:
                row[f"{m}_mean"] = float(values[m][mask].mean())
                row[f"{m}_r_auc"] = r_aucs[m]
            rows.append(row)
    return pd.DataFrame(rows).set_index(["tag", "value"])

