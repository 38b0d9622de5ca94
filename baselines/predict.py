"""Inference: trained members -> :class:`~baselines.prediction.Prediction`, and a whole split -> a submission.

A learned baseline's member is a ``torch.nn.Module`` with

- ``forward(raster, kinematics, noise) -> ModelOutput`` (see :mod:`baselines.batch`),
- ``noise_shape``: ``(K, D)`` of the decoder noise it takes, or None,
- ``config``: its model config dataclass.

At evaluation the noise is keyed by ``(seed, request)``, so a predictor gives the same numbers for a
request whatever batch it is in, and twice in a row.
"""

from __future__ import annotations

import contextlib

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from baselines.batch import model_inputs
from baselines.prediction import Prediction, Predictor
from baselines.rip import EnsembleConfig, rip_combine
from benchmark.data.torch_dataset import collate
from benchmark.errors import BenchmarkError
from benchmark.evaluate import EvaluationResult, evaluate
from benchmark.formats import GroundTruth, Submission, ground_truth_from_arrays, validate_submission

EVAL_SALT = 0  # noise salt at evaluation; training uses 1 + epoch


class ModelPredictor:
    """Predicts with M members: the member itself for M = 1, robust imitative planning for M > 1.

    Args:
        members: trained (or fresh) modules with the interface of this module's docstring.
        ensemble: aggregation rules (its ``size`` is not checked against ``len(members)``).
        seed: salt of the evaluation noise.
        device: where the members run.
        bf16: on CUDA, run the members under bf16 autocast (as training does); the CPU always runs float32.
    """

    def __init__(self, members: Sequence[nn.Module], ensemble: EnsembleConfig | None = None, seed: int = 0,
                 device: str | torch.device = "cpu", bf16: bool = True) -> None:
        self.device = torch.device(device)
        self.bf16 = bf16
        self.members = [member.to(self.device) for member in members]
        self.ensemble = ensemble or EnsembleConfig(size=len(self.members))
        self.seed = seed

    def _autocast(self) -> Any:
        """bf16 autocast on CUDA, as training runs (positions and the loss stay float32); none on the CPU."""
        if self.device.type == "cuda" and self.bf16:
            return torch.autocast("cuda", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    @torch.no_grad()
    def predict(self, batch: Mapping[str, Any]) -> Prediction:
        """Predict a collated batch; members are put in eval mode for the call and restored after.

        Returns:
            trajectories (B, K, 25, 2), weights (B, K), uncertainty (B,), float32 numpy.
        """
        trajectories, log_weights, uncertainty = [], [], []
        for member in self.members:
            was_training = member.training
            member.eval()
            try:
                inputs = model_inputs(batch, self.device, member.noise_shape, (self.seed, EVAL_SALT))
                with self._autocast():
                    out = member(*inputs)
            finally:
                member.train(was_training)
            trajectories.append(out.trajectories.float())
            log_weights.append(torch.log_softmax(out.logits.float(), dim=-1))
            uncertainty.append(out.uncertainty.float())
        traj, weights, u = rip_combine(torch.stack(trajectories), torch.stack(log_weights),
                                       torch.stack(uncertainty), self.ensemble)
        weights = weights.double()
        weights = weights / weights.sum(dim=-1, keepdim=True)  # exact in float64 before the float32 cast
        return Prediction(traj.cpu().numpy().astype(np.float32), weights.cpu().numpy().astype(np.float32),
                          u.cpu().numpy().astype(np.float32))


@dataclass(frozen=True, eq=False)
class SplitPrediction:
    """Predictions of a whole split, with what the scorer and the training loop need beside them.

    Attributes:
        submission: the predictions, checked by :func:`benchmark.formats.validate_submission`.
        ground_truth: (N, T, 2) float32 futures (zeros where ``has_ground_truth`` is False).
        has_ground_truth: (N,) bool.
        seconds: wall time of the prediction loop, data loading included.
    """

    submission: Submission
    ground_truth: np.ndarray
    has_ground_truth: np.ndarray
    seconds: float

    @property
    def requests_per_s(self) -> float:
        """Inference speed."""
        return self.submission.n / max(self.seconds, 1e-9)


def predict_dataset(predictor: Predictor, dataset: Any, batch_size: int = 256, num_workers: int = 0,
                    metadata: Mapping[str, Any] | None = None) -> SplitPrediction:
    """Run ``predictor`` over every request of a map-style ``dataset``, in order.

    Args:
        predictor: any :class:`~baselines.registry.Predictor`.
        dataset: items of the request contract (``RequestDataset`` or ``SyntheticRequests``).
        batch_size: requests per call.
        num_workers: DataLoader workers.
        metadata: stored in the submission (team, method, ...).
    """
    if len(dataset) == 0:
        raise BenchmarkError("the split to predict has no requests")
    on_gpu = getattr(predictor, "device", torch.device("cpu")).type == "cuda"
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=False,
                                         num_workers=num_workers, collate_fn=collate, pin_memory=on_gpu)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("scene_id", "track_id", "is_ood", "trajectories",
                                                          "weights", "uncertainty", "ground_truth", "has_gt")}
    start = time.perf_counter()
    for batch in loader:
        prediction = predictor.predict(batch)
        parts["trajectories"].append(prediction.trajectories)
        parts["weights"].append(prediction.weights)
        parts["uncertainty"].append(prediction.uncertainty)
        parts["scene_id"].append(np.asarray(list(batch["scene_id"]), dtype=str))
        for key, name in (("track_id", "track_id"), ("is_ood", "is_ood"), ("ground_truth", "ground_truth"),
                          ("has_gt", "has_ground_truth")):
            parts[key].append(_numpy(batch[name]))
    seconds = time.perf_counter() - start
    arrays = {k: np.concatenate(v) for k, v in parts.items()}
    report = validate_submission({
        "scene_id": arrays["scene_id"].astype(str),
        "track_id": arrays["track_id"].astype(np.int64),
        "trajectories": arrays["trajectories"].astype(np.float32),
        "weights": arrays["weights"].astype(np.float32),
        "uncertainty": arrays["uncertainty"].astype(np.float32),
        "is_ood": arrays["is_ood"].astype(bool),
        "metadata": dict(metadata or {}),
    })
    submission = report.raise_if_invalid()
    return SplitPrediction(submission, arrays["ground_truth"].astype(np.float32),
                           arrays["has_gt"].astype(bool), seconds)


def score_split(split: SplitPrediction, ground_truth: GroundTruth | None = None, *, n_resamples: int = 0,
                seed: int = 0) -> EvaluationResult | None:
    """Score a split's predictions with the harness scorer (:func:`benchmark.evaluate.evaluate`).

    Args:
        split: predictions of a split.
        ground_truth: the official ground truth (with tags, for breakdowns); default: the futures the
            dataset items carried. Either way only requests with ground truth are scored.
        n_resamples: scene-bootstrap resamples for intervals (0: none, fast enough for every epoch).
        seed: the bootstrap's seed.

    Returns:
        The result, or None when no request of the split has ground truth.
    """
    sub = split.submission
    if ground_truth is None:
        has = split.has_ground_truth
        if not has.any():
            return None
        ground_truth = ground_truth_from_arrays({
            "scene_id": sub.scene_id[has], "track_id": sub.track_id[has],
            "trajectory": split.ground_truth[has].astype(np.float64), "is_ood": sub.is_ood[has],
        })
    keys = set(zip(ground_truth.scene_id.tolist(), ground_truth.track_id.tolist()))
    keep = np.array([key in keys for key in zip(sub.scene_id.tolist(), sub.track_id.tolist())], dtype=bool)
    if not keep.all():
        sub = validate_submission({
            "scene_id": sub.scene_id[keep], "track_id": sub.track_id[keep], "trajectories": sub.trajectories[keep],
            "weights": sub.weights[keep], "uncertainty": sub.uncertainty[keep], "is_ood": sub.is_ood[keep],
            "metadata": dict(sub.metadata),
        }).raise_if_invalid()
    return evaluate(sub, ground_truth, n_resamples=n_resamples, seed=seed)


SUBSET_KEYS = {"in_distribution": "in", "shifted": "shifted", "full": "all"}


def summary_metrics(result: EvaluationResult | None) -> dict[str, float]:
    """The figures the training loop and the CLI show, flat: ``cnll_in``, ``r_auc_cnll_all``, ``min_ade_shifted``, ...

    Means of cNLL, minADE, minFDE and the R-AUC of cNLL, for the in-distribution (``in``), shifted and
    full (``all``) subsets; undefined values (an empty subset) are left out.
    """
    out: dict[str, float] = {}
    if result is None:
        return out
    for subset, suffix in SUBSET_KEYS.items():
        summaries = result.subsets[subset].metrics
        for name, value in (("cnll", summaries["cnll"].mean), ("r_auc_cnll", summaries["cnll"].r_auc),
                            ("min_ade", summaries["min_ade"].mean), ("min_fde", summaries["min_fde"].mean)):
            if value is not None:
                out[f"{name}_{suffix}"] = float(value)
    return out


def _numpy(x: Any) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)
