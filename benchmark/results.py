"""The typed result of :func:`benchmark.evaluate.evaluate` and its JSON document.

The settings (:class:`EvaluationConfig`), the aggregates of each metric on each subset
(:class:`MetricSummary`, :class:`SubsetResult`) and the whole result (:class:`EvaluationResult`), whose
``to_json_dict`` writes the document described in :mod:`benchmark.evaluate`. Undefined values are None,
JSON null, never NaN.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmark import metrics
from benchmark.errors import BenchmarkError
from benchmark.io import atomic_path, atomic_write_text
from benchmark.json_values import json_number

# the official metrics every result shows, in the leaderboard's order
CORE_METRICS = (
    *("min_ade", "min_fde", "avg_ade", "avg_fde", "top1_ade", "top1_fde", "weighted_ade", "weighted_fde"),
    "cnll",
)
# every result is reported on these: all requests, the in-distribution ones, the shifted ones (is_ood)
SUBSETS = ("full", "in_distribution", "shifted")
DISPLACEMENT_METRICS = CORE_METRICS[:-1]
# what EvaluationResult.to_json_dict writes besides the provenance
_DOCUMENT_KEYS = ("seed", "config", "submission", "ground_truth", "warnings", "subsets", "breakdown")


def subset_masks(is_ood: np.ndarray) -> dict[str, np.ndarray]:
    """(N,) bool mask of each of :data:`SUBSETS`, in that order, from the (N,) ``is_ood`` of the ground truth."""
    is_ood = np.asarray(is_ood, dtype=bool)
    return {"full": np.ones(is_ood.shape, dtype=bool), "in_distribution": ~is_ood, "shifted": is_ood}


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
    chunk_size: int = 8192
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
class SetMetric:
    """A figure of a whole subset that is not the mean of a per-request value (an extension).

    Attributes:
        value: the figure; None where undefined on the subset.
        lower_is_better: its direction.
        buckets: of a Waymo mAP, trajectory type -> (requests, AP) for each bucket present.
        bins: of the mode ECE, its reliability diagram: (mean confidence, hit frequency, forecasts) per bin.
        chance: what an uninformative predictor scores, where that is known (OOD PR-AUC: the share shifted).
    """

    value: float | None
    lower_is_better: bool
    buckets: Mapping[str, tuple[int, float]] | None = None
    bins: tuple[tuple[float, float, int], ...] | None = None
    chance: float | None = None


@dataclass(frozen=True)
class SubsetResult:
    """One subset: its size and the summary of every metric.

    ``bootstrap`` holds the scene-bootstrap replicates behind its intervals (not written to JSON); its
    resamples draw the subset's scenes coded as :func:`benchmark.metrics.scene_codes` codes them (sorted
    scene ids), so they are those of every other statistic drawn with the same seed on these requests.
    """

    name: str
    n: int
    n_scenes: int
    metrics: Mapping[str, MetricSummary]
    ood_roc_auc: float | None = None
    ood_roc_auc_ci95: metrics.Interval | None = None
    bootstrap: metrics.SceneBootstrapResult | None = field(default=None, compare=False, repr=False)
    set_metrics: Mapping[str, SetMetric] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class EvaluationResult:
    """The typed result of :func:`evaluate`.

    Attributes:
        subsets: ``full``, ``in_distribution``, ``shifted`` -> :class:`SubsetResult`.
        per_request: one row per ground-truth request, indexed by (scene_id, track_id), in ground-truth
            order: is_ood, uncertainty, every per-request metric, ``hit_mode`` (the mode of least ADE),
            ``waymo_trajectory_type`` (Waymo's trajectory type of the ground truth), and ``tag_<name>`` columns.
        breakdown: rows (tag, value) with n, n_shifted (its shifted requests) and each core metric's mean
            and R-AUC; None without tags.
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
                "set_metrics": {m: _set_metric_json(v) for m, v in s.set_metrics.items()},
            }
            for name, s in self.subsets.items()
        }
        if self.breakdown is not None:
            doc["breakdown"] = _breakdown_json(self.breakdown)
        return doc

    def retention_curves(self, subset: str, metric: str = "cnll") -> metrics.RetentionCurves:
        """The (n + 1,) retention curves of a lower-is-better ``metric`` on ``subset`` (n requests), by the
        submitted U, optimal and random (:func:`benchmark.metrics.retention_curves`)."""
        rows = subset_masks(self.per_request["is_ood"].to_numpy(bool))[subset]
        return metrics.retention_curves(self.per_request[metric].to_numpy(np.float64)[rows],
                                        self.per_request["uncertainty"].to_numpy(np.float64)[rows])

    def shifted_share(self) -> np.ndarray:
        """(N + 1,) share of shifted requests among those retained, the most certain first, on the full set
        (:func:`benchmark.metrics.shifted_share_curve`)."""
        return metrics.shifted_share_curve(self.per_request["uncertainty"].to_numpy(np.float64),
                                           self.per_request["is_ood"].to_numpy(bool))

    def without_replicates(self) -> EvaluationResult:
        """This result without its subsets' bootstrap replicates, as :meth:`from_json_dict` gives it back."""
        return replace(self, subsets={name: replace(s, bootstrap=None) for name, s in self.subsets.items()})

    @classmethod
    def from_json_dict(cls, doc: Mapping[str, Any], per_request: pd.DataFrame) -> EvaluationResult:
        """The result whose :meth:`to_json_dict` is ``doc``, with its per-request table.

        ``from_json_dict(r.to_json_dict(), r.per_request).to_json_dict() == r.to_json_dict()``. What the
        document does not hold is not restored: the subsets' ``bootstrap`` replicates are None, the
        breakdown's tag values come back as text, and an undefined interval end is NaN.

        Args:
            doc: a document written by :meth:`to_json_dict` of this schema version.
            per_request: the :attr:`per_request` table, indexed by (scene_id, track_id).

        Raises:
            KeyError, TypeError, ValueError: ``doc`` is not such a document.
        """
        config = EvaluationConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in doc["config"].items()})
        subsets = {
            name: SubsetResult(name, int(s["n"]), int(s["n_scenes"]),
                               {m: _summary_from_json(v) for m, v in s["metrics"].items()}, s["ood_roc_auc"],
                               _interval_from_json(s.get("ood_roc_auc_ci95")),
                               set_metrics={m: _set_metric_from_json(v) for m, v in s.get("set_metrics", {}).items()})
            for name, s in doc["subsets"].items()
        }
        return cls(
            subsets=subsets,
            per_request=per_request,
            breakdown=_breakdown_from_json(doc["breakdown"]) if "breakdown" in doc else None,
            config=config,
            provenance={k: v for k, v in doc.items() if k not in _DOCUMENT_KEYS},
            submission_source=doc["submission"]["source"],
            ground_truth_source=doc["ground_truth"]["source"],
            submission_metadata=dict(doc["submission"]["metadata"]),
            num_modes=int(doc["submission"]["num_modes"]),
            warnings=tuple(doc["warnings"]),
            metric_names=tuple(next(iter(subsets.values())).metrics) if subsets else (),
        )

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


def _set_metric_json(m: SetMetric) -> dict[str, Any]:
    out: dict[str, Any] = {"value": json_number(m.value), "lower_is_better": m.lower_is_better}
    if m.buckets is not None:
        out["buckets"] = {name: {"n": n, "ap": json_number(ap)} for name, (n, ap) in m.buckets.items()}
    if m.bins is not None:
        out["bins"] = [{"confidence": json_number(c), "frequency": json_number(f), "n": n} for c, f, n in m.bins]
    if m.chance is not None:
        out["chance"] = json_number(m.chance)
    return out


def _set_metric_from_json(doc: Mapping[str, Any]) -> SetMetric:
    buckets = doc.get("buckets")
    bins = doc.get("bins")
    return SetMetric(
        value=doc["value"], lower_is_better=bool(doc["lower_is_better"]),
        buckets=None if buckets is None else {name: (int(b["n"]), b["ap"]) for name, b in buckets.items()},
        bins=None if bins is None else tuple((b["confidence"], b["frequency"], int(b["n"])) for b in bins),
        chance=doc.get("chance"),
    )


def _interval_json(interval) -> dict[str, float | None] | None:
    if interval is None:
        return None
    return {"low": json_number(interval.low), "high": json_number(interval.high)}


def _interval_from_json(doc: Mapping[str, float | None] | None) -> metrics.Interval | None:
    if doc is None:
        return None
    return metrics.Interval(*(math.nan if doc[end] is None else float(doc[end]) for end in ("low", "high")))


def _summary_from_json(doc: Mapping[str, Any]) -> MetricSummary:
    return MetricSummary(
        mean=doc["mean"], r_auc=doc["r_auc"], r_auc_random=doc["r_auc_random"], r_auc_optimal=doc["r_auc_optimal"],
        prr=doc["prr"], ci95=_interval_from_json(doc["ci95"]), lower_is_better=bool(doc["lower_is_better"]),
        r_auc_ci95=_interval_from_json(doc.get("r_auc_ci95")), f_auc=doc.get("f_auc"), f95=doc.get("f95"),
        f_auc_ci95=_interval_from_json(doc.get("f_auc_ci95")),
    )


def _breakdown_from_json(doc: Mapping[str, Any]) -> pd.DataFrame:
    rows = []
    for tag, values in doc.items():
        for value, cell in values.items():
            row = {"tag": tag, "value": value, "n": int(cell["n"]), "n_shifted": int(cell["n_shifted"])}
            for m in CORE_METRICS:
                for statistic in ("mean", "r_auc"):
                    number = cell["metrics"][m][statistic]
                    row[f"{m}_{statistic}"] = math.nan if number is None else float(number)
            rows.append(row)
    return pd.DataFrame(rows).set_index(["tag", "value"])


def _breakdown_json(table: pd.DataFrame) -> dict[str, Any]:
    doc: dict[str, Any] = {}
    for (tag, value), row in table.iterrows():
        metrics_doc = {m: {"mean": json_number(row[f"{m}_mean"]), "r_auc": json_number(row[f"{m}_r_auc"])}
                       for m in CORE_METRICS}
        doc.setdefault(tag, {})[str(value)] = {"n": int(row["n"]), "n_shifted": int(row["n_shifted"]),
                                               "metrics": metrics_doc}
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

