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
  with ``EvaluationConfig.ood_interval``).

A value that is undefined (an empty subset, F-beta with nothing acceptable, ROC-AUC with one class)
is None, and JSON null, never a number.

JSON document (``EvaluationResult.to_json_dict()``), stable core::

    schema_version, package_version, git_commit, python, seed, config{...},
    submission{source, n, num_modes, metadata, weight_normalization}, ground_truth{source, n},
    warnings[...],
    subsets.{full,in_distribution,shifted}.{n, n_scenes, ood_roc_auc,
        metrics.<name>.{mean, r_auc, r_auc_random, r_auc_optimal, prr, ci95{low, high}, lower_is_better}}

with ``<name>`` one of min_ade, min_fde, avg_ade, avg_fde, top1_ade, top1_fde, weighted_ade,
weighted_fde, cnll (official), log_likelihood, and the extensions under their own names (miss_rate_2m,
brier_min_fde, min_ade_1s .. min_fde_5s); ``r_auc_ci95``, ``f_auc``, ``f95``, ``f_auc_ci95`` and
``ood_roc_auc_ci95`` where computed, and
``breakdown.<tag>.<value>.{n, metrics.<name>.{mean, r_auc}}`` when the ground truth has tags (extension).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import sys
import types
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmark import metrics
from benchmark.errors import BenchmarkError, InvalidInputError
from benchmark.formats import GroundTruth, Submission, load_ground_truth, load_submission
from benchmark.formats.keys import ProblemList, match_keys
from benchmark.formats.validate import constant_uncertainty
from benchmark.io import atomic_path, atomic_write_text
from benchmark.provenance import provenance

# the official metrics every result shows, in the leaderboard's order
CORE_METRICS = (
    *("min_ade", "min_fde", "avg_ade", "avg_fde", "top1_ade", "top1_fde", "weighted_ade", "weighted_fde"),
    "cnll",
)
SUBSETS = ("full", "in_distribution", "shifted")
DISPLACEMENT_METRICS = CORE_METRICS[:-1]


@dataclass(frozen=True)
class EvaluationConfig:
    """Every setting that changes a number of the result.

    Attributes:
        n_resamples: scene-bootstrap resamples per interval; 0 gives no intervals.
        seed: seed of the bootstrap generator.
        confidence: coverage of every interval (the ``ci95`` keys hold it; 0.95 by default).
        f_threshold: F-beta's acceptable error, in the metric's unit (metres); 1.0 as ``sdc/config.py``.
        f_beta: F-beta's beta; 1.0 (F1) as ``sdc/config.py``.
        f_metrics: the error metrics F-beta retention is computed for (the devkit does every
            min/avg/top1/weighted ADE and FDE).
        r_auc_intervals: metrics whose R-AUC also gets a bootstrap interval (each costs one weighted
            R-AUC per resample and subset).
        f_auc_intervals: metrics of ``f_metrics`` whose F-beta AUC also gets a bootstrap interval
            (``f_auc_ci95``, of the resamples where it is defined); ``f_beta ** 2`` must be an integer.
        ood_interval: whether the full set's OOD ROC-AUC gets a bootstrap interval (``ood_roc_auc_ci95``).
        chunk_size: requests per chunk of the per-request metrics; does not change any result.
        workers: threads for the per-request metrics; does not change any result. (The bootstrap runs in one
            thread: its many small NumPy calls contend for the GIL, and two threads measured no faster.)
        normalize_weights: the opt-in weight rule the submission was loaded with, or None.
    """

    n_resamples: int = 1000
    seed: int = 0
    confidence: float = 0.95
    f_threshold: float = 1.0
    f_beta: float = 1.0
    f_metrics: tuple[str, ...] = DISPLACEMENT_METRICS
    r_auc_intervals: tuple[str, ...] = ("cnll",)
    chunk_size: int = 2048
    workers: int = 1
    normalize_weights: str | None = None
    f_auc_intervals: tuple[str, ...] = ()
    ood_interval: bool = False


@dataclass(frozen=True)
class MetricSummary:
    """Aggregates of one per-request metric on one subset (None: undefined)."""

    mean: float | None
    r_auc: float | None
    r_auc_random: float | None
    r_auc_optimal: float | None
    prr: float | None
    ci95: metrics.Interval | None
    lower_is_better: bool
    r_auc_ci95: metrics.Interval | None = None
    f_auc: float | None = None
    f95: float | None = None
    f_auc_ci95: metrics.Interval | None = None


@dataclass(frozen=True)
class SubsetResult:
    """One subset: its size and the summary of every metric.

    ``bootstrap`` holds the scene-bootstrap replicates behind its intervals (not written to JSON); its
    resamples draw the subset's scenes coded in order of first appearance.
    """

    name: str
    n: int
    n_scenes: int
    metrics: Mapping[str, MetricSummary]
    ood_roc_auc: float | None = None
    ood_roc_auc_ci95: metrics.Interval | None = None
    bootstrap: metrics.SceneBootstrapResult | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, eq=False)
class EvaluationResult:
    """The typed result of :func:`evaluate`.

    Attributes:
        subsets: ``full``, ``in_distribution``, ``shifted`` -> :class:`SubsetResult`.
        per_request: one row per ground-truth request, indexed by (scene_id, track_id), in ground-truth
            order: is_ood, uncertainty, every per-request metric, and ``tag_<name>`` columns.
        breakdown: rows (tag, value) with n and each core metric's mean and R-AUC; None without tags.
        config: the settings used. provenance: schema/package version, git commit, Python.
        submission_source, ground_truth_source: the files (or ``"<arrays>"``).
        submission_metadata: the submission's metadata. num_modes: its padded K.
        warnings: messages about the input that did not stop scoring (all-equal uncertainty).
        metric_names: every per-request metric, in the order of :func:`benchmark.metrics.metric_names`.
    """

    subsets: Mapping[str, SubsetResult]
    per_request: pd.DataFrame
    breakdown: pd.DataFrame | None
    config: EvaluationConfig
    provenance: Mapping[str, Any]
    submission_source: str
    ground_truth_source: str
    submission_metadata: Mapping[str, Any]
    num_modes: int
    warnings: tuple[str, ...] = ()
    metric_names: tuple[str, ...] = ()

    @property
    def seed(self) -> int:
        """Seed of the bootstrap resampling."""
        return self.config.seed

    def to_json_dict(self) -> dict[str, Any]:
        """The JSON document described in the module docstring (NaN never appears: undefined is null)."""
        doc: dict[str, Any] = dict(self.provenance)
        doc["seed"] = self.config.seed
        doc["config"] = asdict(self.config)
        doc["submission"] = {
            "source": self.submission_source,
            "n": int(len(self.per_request)),
            "num_modes": self.num_modes,
            "metadata": dict(self.submission_metadata),
            "weight_normalization": self.config.normalize_weights,
        }
        doc["ground_truth"] = {"source": self.ground_truth_source, "n": int(len(self.per_request))}
        doc["warnings"] = list(self.warnings)
        doc["subsets"] = {
            name: {
                "n": s.n,
                "n_scenes": s.n_scenes,
                "ood_roc_auc": s.ood_roc_auc,
                **({"ood_roc_auc_ci95": _interval_json(s.ood_roc_auc_ci95)} if self.config.ood_interval else {}),
                "metrics": {m: _summary_json(v, m, self.config) for m, v in s.metrics.items()},
            }
            for name, s in self.subsets.items()
        }
        if self.breakdown is not None:
            doc["breakdown"] = _breakdown_json(self.breakdown)
        return doc

    def save_json(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`to_json_dict` atomically (strict JSON: no NaN)."""
        atomic_write_text(path, json.dumps(self.to_json_dict(), indent=2, allow_nan=False) + "\n")

    def save_per_request(self, path: str | os.PathLike[str]) -> None:
        """Write :attr:`per_request` atomically as ``.parquet`` or ``.csv`` (key columns first)."""
        suffix = check_output_path(path, (".parquet", ".csv"))
        table = self.per_request.reset_index()
        with atomic_path(path) as tmp:
            if suffix == ".csv":
                table.to_csv(tmp, index=False)
            else:
                table.to_parquet(tmp, index=False)


def _summary_json(m: MetricSummary, name: str, config: EvaluationConfig) -> dict[str, Any]:
    out: dict[str, Any] = {
        "mean": m.mean,
        "r_auc": m.r_auc,
        "r_auc_random": m.r_auc_random,
        "r_auc_optimal": m.r_auc_optimal,
        "prr": m.prr,
        "ci95": _interval_json(m.ci95),
        "lower_is_better": m.lower_is_better,
    }
    if name in config.r_auc_intervals:
        out["r_auc_ci95"] = _interval_json(m.r_auc_ci95)
    if name in config.f_metrics:
        out["f_auc"], out["f95"] = m.f_auc, m.f95
    if name in config.f_auc_intervals:
        out["f_auc_ci95"] = _interval_json(m.f_auc_ci95)
    return out


def _interval_json(interval) -> dict[str, float | None] | None:
    if interval is None:
        return None
    return {"low": _num(interval.low), "high": _num(interval.high)}


def _breakdown_json(table: pd.DataFrame) -> dict[str, Any]:
    doc: dict[str, Any] = {}
    for (tag, value), row in table.iterrows():
        metrics_doc = {m: {"mean": _num(row[f"{m}_mean"]), "r_auc": _num(row[f"{m}_r_auc"])} for m in CORE_METRICS}
        doc.setdefault(tag, {})[str(value)] = {"n": int(row["n"]), "metrics": metrics_doc}
    return doc


def check_output_path(path: str | os.PathLike[str], suffixes: tuple[str, ...]) -> str:
    """The suffix of an output path, or a one-line error when it is not one of ``suffixes``."""
    suffix = Path(path).suffix.lower()
    if suffix not in suffixes:
        wanted = " or ".join(suffixes)
        raise BenchmarkError(f"output {os.fspath(path)} must end in {wanted}; got {suffix or 'no suffix'!r}")
    if suffix == ".parquet" and importlib.util.find_spec("pyarrow") is None:
        raise BenchmarkError(f"writing {os.fspath(path)} needs pyarrow (pip install 'shifts-bench[report]'); or use .csv")
    return suffix


def _num(value: Any) -> float | None:
    """A float, or None when undefined (NaN, inf, None)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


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


def evaluate(
    submission: Submission,
    ground_truth: GroundTruth,
    *,
    n_resamples: int = 1000,
    seed: int = 0,
    confidence: float = 0.95,
    f_threshold: float = 1.0,
    f_beta: float = 1.0,
    f_metrics: tuple[str, ...] = DISPLACEMENT_METRICS,
    r_auc_intervals: tuple[str, ...] = ("cnll",),
    chunk_size: int = 2048,
    workers: int = 1,
    f_auc_intervals: tuple[str, ...] = (),
    ood_interval: bool = False,
) -> EvaluationResult:
    """Score a validated submission against ground truth.

    Args:
        submission: a validated :class:`Submission` (rows in any order).
        ground_truth: the :class:`GroundTruth`; its ``is_ood`` defines the subsets.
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
        InvalidInputError: the submission's keys are not exactly the ground truth's (every key listed).
        BenchmarkError: an option is out of range.
    """
    config = EvaluationConfig(
        n_resamples, seed, confidence, f_threshold, f_beta, tuple(f_metrics), tuple(r_auc_intervals), chunk_size,
        workers, submission.weight_normalization, tuple(f_auc_intervals), bool(ood_interval),
    )
    _check_config(config)
    sub_row = _rows_for_ground_truth(submission, ground_truth)
    gt_row = np.empty_like(sub_row)
    gt_row[sub_row] = np.arange(sub_row.size)
    identity = bool(np.array_equal(sub_row, np.arange(sub_row.size)))
    truth = ground_truth.trajectory if identity else ground_truth.trajectory[gt_row]  # in submission order
    values = metrics.per_request_metrics(
        submission.trajectories,
        submission.weights,
        truth,
        None if submission.mode_mask.all() else submission.mode_mask,
        chunk_size=chunk_size,
        workers=workers,
    )
    values = {name: v if identity else v[sub_row] for name, v in values.items()}  # ground-truth order
    uncertainty = submission.uncertainty[sub_row].astype(np.float64)
    scenes = pd.factorize(ground_truth.scene_id)[0]
    is_ood = np.asarray(ground_truth.is_ood, dtype=bool)

    masks = {"full": np.ones(is_ood.size, dtype=bool), "in_distribution": ~is_ood, "shifted": is_ood}
    subsets = {
        name: _subset(name, mask, values, uncertainty, scenes, is_ood, config) for name, mask in masks.items()
    }
    per_request = pd.DataFrame(
        {"is_ood": is_ood, "uncertainty": uncertainty, **values}
        | {f"tag_{tag}": np.asarray(column) for tag, column in ground_truth.tags.items()},
        index=pd.MultiIndex.from_arrays([ground_truth.scene_id, ground_truth.track_id], names=["scene_id", "track_id"]),
    )
    breakdown = _breakdown(ground_truth.tags, values, uncertainty) if ground_truth.tags else None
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


def _subset(name, mask, values, uncertainty, scenes, is_ood, config) -> SubsetResult:
    """Aggregates of every metric over the requests selected by ``mask`` (scored on them alone)."""
    n = int(mask.sum())
    if n == 0:
        empty = {m: MetricSummary(None, None, None, None, None, None, metrics.LOWER_IS_BETTER[m]) for m in values}
        return SubsetResult(name, 0, 0, empty, None)
    u = uncertainty[mask]
    sub_values = {m: v[mask] for m, v in values.items()}
    scene_index = pd.factorize(scenes[mask])[0]
    order = metrics.sort_uncertainty(u)
    errors = {m: v for m, v in sub_values.items() if metrics.LOWER_IS_BETTER[m]}
    r_aucs = metrics.r_auc_many(errors, order=order)
    with_ood = name == "full" and 0 < is_ood.sum() < is_ood.size
    boot = _bootstrap(sub_values, u, scene_index, is_ood[mask] if with_ood and config.ood_interval else None, config)
    intervals = _intervals(boot)
    retention = metrics.official_retention_order(u) if config.f_metrics else None  # shared by every F-beta
    summaries = {}
    for m, v in sub_values.items():
        lower = metrics.LOWER_IS_BETTER[m]
        f_auc = f95 = None
        if m in config.f_metrics:
            f = metrics.f_beta_retention(v, u, threshold=config.f_threshold, beta=config.f_beta,
                                         retention_order=retention)
            f_auc, f95 = _num(f.f_auc), _num(f.f95)
        random = optimal = None
        if lower:  # each computed once: the PRR is made of these and of the R-AUC
            random, optimal = metrics.r_auc_random(v), metrics.r_auc_optimal(v)
        summaries[m] = MetricSummary(
            mean=_num(v.mean()),
            r_auc=_num(r_aucs[m]) if lower else None,
            r_auc_random=_num(random) if lower else None,
            r_auc_optimal=_num(optimal) if lower else None,
            prr=_num(metrics.prr_of(r_aucs[m], random, optimal)) if lower else None,
            ci95=intervals.get((m, "mean")),
            lower_is_better=lower,
            r_auc_ci95=intervals.get((m, "r_auc")),
            f_auc=f_auc,
            f95=f95,
            f_auc_ci95=intervals.get((m, "f_auc")),
        )
    ood = _num(metrics.ood_roc_auc(u, is_ood[mask], order=order)) if with_ood else None
    return SubsetResult(name, n, int(scene_index.max()) + 1, summaries, ood, intervals.get(("", "ood_roc_auc")), boot)


def _bootstrap(values, u, scene_index, is_ood, config) -> metrics.SceneBootstrapResult | None:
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


def _breakdown(tags: Mapping[str, np.ndarray], values, uncertainty) -> pd.DataFrame:
    """n, mean and R-AUC of each core metric for every tag value (trajectory tags: where True)."""
    rows = []
    for tag, column in sorted(tags.items()):
        column = np.asarray(column)
        groups = [(True, column)] if column.dtype.kind == "b" else [(v, column == v) for v in np.unique(column)]
        for value, mask in groups:
            if not mask.any():
                continue
            order = metrics.sort_uncertainty(uncertainty[mask])
            r_aucs = metrics.r_auc_many({m: values[m][mask] for m in CORE_METRICS}, order=order)
            row = {"tag": tag, "value": value, "n": int(mask.sum())}
            for m in CORE_METRICS:
                row[f"{m}_mean"] = float(values[m][mask].mean())
                row[f"{m}_r_auc"] = r_aucs[m]
            rows.append(row)
    return pd.DataFrame(rows).set_index(["tag", "value"])


class _CallableModule(types.ModuleType):
    """Lets ``benchmark.evaluate(...)`` call :func:`evaluate` although the name is also this module's."""

    def __call__(self, *args: Any, **kwargs: Any) -> EvaluationResult:
        return evaluate(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
