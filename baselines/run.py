"""Train (or reuse), predict, write and score a baseline: what ``bench run-baseline`` and ``bench predict`` call.

A learned baseline's members are trained into ``runs/<name>/<preset>-seed<seed>-<fingerprint>/member-<m>/``
where the fingerprint hashes the full config, the seed and the training data; a later run with the same
three finds the finished checkpoints there and only predicts, and an interrupted one resumes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from baselines.predict import ModelPredictor, SplitPrediction, predict_dataset, score_split, summary_metrics
from baselines.prediction import Predictor
from baselines.registry import BaselineSpec, config_from_dict, config_to_dict, get_baseline
from baselines.checkpoint import load_checkpoint
from baselines.distributed import check_device, init_distributed, shutdown_distributed
from baselines.train import EpochRecord, train
from benchmark.errors import BenchmarkError
from benchmark.evaluate import EvaluationResult
from benchmark.formats import save_submission
from benchmark.provenance import package_version


def open_split(data_dir: str | os.PathLike[str], split: str, raster: bool = True,
               raster_cache: str | os.PathLike[str] | None = None) -> Any:
    """The torch dataset of a named split (``train``, ``dev``, ``eval``, ``dev_in``, ...) of a dataset folder.

    Args:
        raster: draw the 17 x 128 x 128 rasters (the data layer's default ``RasterConfig``); False for
            baselines that do not look at them.
        raster_cache: a folder for lossless raster caches (:mod:`benchmark.data.raster_cache`): the split's
            rasters are drawn once into ``<raster_cache>/<split>-<key>/`` (or found there) and read back.
    """
    from benchmark.data.raster_cache import build_raster_cache, cache_key
    from benchmark.data.render import RasterConfig
    from benchmark.data.torch_dataset import RequestDataset

    dataset = RequestDataset(Path(data_dir), split=split, raster_config=RasterConfig() if raster else None)
    if raster_cache is None or not raster:
        return dataset
    index, config = dataset.index, dataset.raster_config
    path = build_raster_cache(index, config, Path(raster_cache) / f"{split}-{cache_key(index, config)[:16]}")
    return RequestDataset(index, raster_config=config, raster_cache=path)


def default_data_dir() -> Path:
    """The embedded default benchmark (simulated with SUMO on first use, then cached)."""
    from benchmark.world.generate import ensure_benchmark  # the package-level lazy export recurses on first use

    return Path(ensure_benchmark("default"))


def data_fingerprint(dataset: Any) -> str:
    """Identifies training data: the split and the folder index's fingerprint of a ``RequestDataset``
    (which changes when any scene file or the tags file does), or a dataset's own ``fingerprint``."""
    index = getattr(dataset, "index", None)
    if index is not None and getattr(index, "fingerprint", ""):
        return f"{index.split}:{index.n}:{index.fingerprint}"
    own = getattr(dataset, "fingerprint", None)
    if own is None:
        raise BenchmarkError(f"cannot tell which data a {type(dataset).__name__} holds: it has no fingerprint")
    return str(own)


@dataclass(frozen=True, eq=False)
class TrainedBaseline:
    """A baseline ready to predict.

    Attributes:
        spec: the registry entry.
        preset: preset name, or None for a config passed in.
        config: the exact config.
        seed: run seed (members use seed, seed + 1, ...).
        members: trained modules (learned baselines) or the predictor itself.
        run_dir: where the members' checkpoints are (None for baselines that do not train).
        train_seconds: total training time of all members, earlier interrupted runs included.
        reused: every member came from a finished checkpoint; nothing was trained now.
        history: per member, its epoch records.
        best_epochs: per member, the 1-based epoch its ``best.pt`` (the loaded weights) holds.
    """

    spec: BaselineSpec
    preset: str | None
    config: Any
    seed: int
    members: list[Any]
    run_dir: Path | None = None
    train_seconds: float = 0.0
    reused: bool = False
    history: list[list[EpochRecord]] = field(default_factory=list)
    best_epochs: list[int] = field(default_factory=list)

    def predictor(self, device: str | torch.device = "cpu") -> Predictor:
        """The predictor of the trained members (RIP when there are several)."""
        if not self.spec.trains:
            return self.members[0]
        return ModelPredictor(self.members, ensemble=self.config.ensemble, seed=self.seed, device=device)


def resolve_config(spec: BaselineSpec, preset: str | None, epochs: int | None) -> Any:
    """The preset's config, with the training schedule stretched to ``epochs`` when given."""
    config = spec.config(preset)
    if epochs is not None:
        if not spec.trains:
            raise BenchmarkError(f"baseline {spec.name!r} does not train; --epochs does not apply")
        config = dataclasses.replace(config, train=config.train.with_epochs(epochs))
    return config


def train_baseline(name: str, preset: str | None = None, *, data_dir: str | os.PathLike[str] | None = None,
                   datasets: Mapping[str, Any] | None = None, epochs: int | None = None, device: str = "cpu",
                   seed: int = 0, runs_dir: str | os.PathLike[str] = "runs", progress: bool = False,
                   loader_workers: int | None = None,
                   raster_cache: str | os.PathLike[str] | None = None) -> TrainedBaseline:
    """Train every member of a baseline, or load them when a finished run with the same fingerprint exists.

    Under ``torchrun`` every rank must call this; all ranks return the trained members.

    Args:
        name: registry name.
        preset: preset name (the baseline's default when None).
        data_dir: dataset folder with ``train`` and ``dev`` splits (default benchmark when both this and
            ``datasets`` are None).
        datasets: in-memory splits ``{"train": ..., "dev": ...}`` used instead of ``data_dir``.
        epochs: total epochs (the schedule keeps its AdamW/SGD proportions).
        device: ``"cpu"`` or ``"cuda"``.
        seed: run seed.
        runs_dir: root of the run folders.
        progress: rich progress bars.
        loader_workers: DataLoader workers per rank (default: the preset's ``num_workers``); not part
            of the fingerprint, as the weights do not depend on it.
        raster_cache: read the rasters from lossless caches in this folder (built on first use, see
            :func:`open_split`); not part of the fingerprint either: the batches are bitwise the same.
    """
    check_device(device)  # before any data is opened (first use may simulate the whole benchmark)
    spec = get_baseline(name)
    preset = preset or spec.default_preset
    config = resolve_config(spec, preset, epochs)
    if not spec.trains:
        return TrainedBaseline(spec, preset, config, seed, [spec.factory(config, seed)])
    splits = _splits(data_dir, datasets, ("train", "dev"), raster_cache=raster_cache)
    ctx = init_distributed(device)
    run_info = {"baseline": name, "preset": preset, "config": config_to_dict(config), "seed": seed,
                "data": data_fingerprint(splits["train"])}
    key = hashlib.sha256(json.dumps(run_info, sort_keys=True).encode()).hexdigest()[:12]
    run_dir = Path(runs_dir) / name / f"{preset}-seed{seed}-{key}"
    members, histories, best_epochs, seconds, reused = [], [], [], 0.0, True
    for m in range(config.ensemble.size):
        model = spec.factory(config, seed + m)
        result = train(model, config.train, splits["train"], splits["dev"],
                       out_dir=run_dir / f"member-{m}", seed=seed + m, run_info={**run_info, "member": m},
                       device=ctx.device, resume=True, progress=progress, num_workers=loader_workers)
        model.load_state_dict(load_checkpoint(result.best_path, ctx.device)["model"])
        members.append(model)
        histories.append(result.history)
        best_epochs.append(result.best_epoch)
        seconds += result.train_seconds
        reused &= result.resumed_epochs == config.train.epochs
    return TrainedBaseline(spec, preset, config, seed, members, run_dir, seconds, reused, histories, best_epochs)


def _splits(data_dir: Any, datasets: Mapping[str, Any] | None, names: tuple[str, ...],
            raster: bool = True, raster_cache: Any = None) -> dict[str, Any]:
    if datasets is not None:
        missing = [n for n in names if n not in datasets]
        if missing:
            raise BenchmarkError(f"datasets must have the splits {', '.join(names)}; missing {', '.join(missing)}")
        return {n: datasets[n] for n in names}
    root = Path(data_dir) if data_dir is not None else default_data_dir()
    return {n: open_split(root, n, raster, raster_cache) for n in names}


@dataclass(frozen=True, eq=False)
class RunResult:
    """What ``bench run-baseline`` reports.

    Attributes:
        trained: the trained baseline.
        dev, eval: predictions of the dev and eval splits.
        dev_result, eval_result: their scores by :func:`benchmark.evaluate.evaluate` (None without ground truth).
        submission_path: the eval submission written, or None.
    """

    trained: TrainedBaseline
    dev: SplitPrediction
    eval: SplitPrediction
    dev_result: EvaluationResult | None
    eval_result: EvaluationResult | None
    submission_path: Path | None

    @property
    def eval_metrics(self) -> dict[str, float]:
        """Flat eval figures (:func:`baselines.predict.summary_metrics`)."""
        return summary_metrics(self.eval_result)


def run_baseline(name: str, preset: str | None = None, *, data_dir: str | os.PathLike[str] | None = None,
                 datasets: Mapping[str, Any] | None = None, epochs: int | None = None, device: str = "cpu",
                 out: str | os.PathLike[str] | None = None, pb: bool = False, seed: int = 0,
                 runs_dir: str | os.PathLike[str] = "runs", team: str = "shifts-bench",
                 batch_size: int = 256, progress: bool = False, loader_workers: int | None = None,
                 raster_cache: str | os.PathLike[str] | None = None) -> RunResult | None:
    """Train or reuse a baseline, predict dev and eval, write the eval submission, score both.

    Args:
        out: submission path (``.npz``); None writes nothing. ``pb`` also writes the Shifts protobuf
            form beside it (same stem, ``.pb``).
        team: the submission's ``team`` metadata.
        loader_workers: DataLoader workers per rank in training, and of the dev and eval predictions.
        raster_cache: as :func:`train_baseline`, for training and for the dev and eval predictions.
        Others: as :func:`train_baseline`; ``datasets`` must then also hold ``"eval"``.

    Returns:
        The result on rank 0; None on the other ranks of a torchrun job. Under torchrun the process
        group is left after training, so rank 0 predicts and scores alone.
    """
    check_device(device)
    resolve_config(get_baseline(name), preset, epochs)  # unknown names and presets fail before any work
    if datasets is None and data_dir is None:
        data_dir = default_data_dir()
    trained = train_baseline(name, preset, data_dir=data_dir, datasets=datasets, epochs=epochs, device=device,
                             seed=seed, runs_dir=runs_dir, progress=progress, loader_workers=loader_workers,
                             raster_cache=raster_cache)
    if shutdown_distributed() != 0:  # training was the distributed part; rank 0 predicts alone
        return None
    splits = _splits(data_dir, datasets, ("dev", "eval"), raster=trained.spec.needs_raster, raster_cache=raster_cache)
    predictor = trained.predictor(device)
    metadata = {"team": team, "method": name, "preset": trained.preset, "seed": seed,
                "training_seconds": round(trained.train_seconds, 3), "package_version": package_version(),
                "description": trained.spec.description, "config": config_to_dict(trained.config)}
    workers = loader_workers or 0
    dev = predict_dataset(predictor, splits["dev"], batch_size=batch_size, num_workers=workers, metadata=metadata)
    ev = predict_dataset(predictor, splits["eval"], batch_size=batch_size, num_workers=workers, metadata=metadata)
    path = None
    if out is not None:
        path = write_submission(ev, out, pb=pb)
    return RunResult(trained, dev, ev, score_split(dev), _score(ev, data_dir if datasets is None else None, "eval"),
                     path)


def _score(split: SplitPrediction, data_dir: Any, name: str) -> EvaluationResult | None:
    """Score against the folder's official ground truth (with tags) when there is a folder, else the items' futures."""
    if data_dir is None:
        return score_split(split)
    from benchmark.data import ground_truth_for

    ground_truth = ground_truth_for(Path(data_dir), name, skip_invalid=True)  # a public copy has no futures
    return score_split(split, ground_truth) if ground_truth.n else None


def write_submission(split: SplitPrediction, out: str | os.PathLike[str], pb: bool = False) -> Path:
    """Write a split's submission to ``out`` (and ``out`` with suffix ``.pb`` when ``pb``)."""
    path = Path(out)
    save_submission(split.submission, path)
    if pb:
        save_submission(split.submission, path.with_suffix(".pb"))
    return path


@dataclass(frozen=True, eq=False)
class PredictResult:
    """What ``bench predict`` reports: the split's predictions, their score, where they were written."""

    prediction: SplitPrediction
    result: EvaluationResult | None
    submission_path: Path | None

    @property
    def metrics(self) -> dict[str, float]:
        """Flat figures (:func:`baselines.predict.summary_metrics`)."""
        return summary_metrics(self.result)


def load_trained(name: str, checkpoint: str | os.PathLike[str], device: str = "cpu") -> TrainedBaseline:
    """Rebuild a trained baseline from a checkpoint file or a run folder (``member-*/best.pt``).

    Raises:
        BenchmarkError: no checkpoint there, or one of another baseline.
    """
    spec = get_baseline(name)
    if not spec.trains:
        raise BenchmarkError(f"baseline {name!r} does not train and has no checkpoints; use bench run-baseline")
    root = Path(checkpoint)
    paths = [root] if root.is_file() else sorted(root.glob("member-*/best.pt")) or [root / "best.pt"]
    members, config, seed = [], None, 0
    for path in paths:
        state = load_checkpoint(path, device)
        run = state.get("run") or {}
        if run.get("baseline") != name:
            raise BenchmarkError(f"{path} is a checkpoint of baseline {run.get('baseline')!r}, not {name!r}")
        config = config_from_dict(spec.config_cls, run["config"])
        seed = int(run.get("seed", 0))
        model = spec.factory(config, state["seed"])
        model.load_state_dict(state["model"])
        members.append(model)
    return TrainedBaseline(spec, run.get("preset"), config, seed, members, root if root.is_dir() else root.parent)


def predict_checkpoint(name: str, checkpoint: str | os.PathLike[str] | None = None, *,
                       data_dir: str | os.PathLike[str] | None = None, dataset: Any | None = None, split: str = "eval",
                       out: str | os.PathLike[str] | None = None, pb: bool = False, device: str = "cpu",
                       batch_size: int = 256, preset: str | None = None) -> PredictResult:
    """Inference only: predict one split with a trained checkpoint (and write its submission).

    A baseline that does not train (``constant_velocity``) takes no checkpoint: its ``preset`` (the
    default when None) predicts as it is.

    Raises:
        BenchmarkError: a learned baseline without a checkpoint, or a checkpoint for one that does not train.
    """
    check_device(device)
    spec = get_baseline(name)
    if not spec.trains:
        if checkpoint is not None:
            raise BenchmarkError(f"baseline {name!r} does not train and takes no checkpoint; leave --checkpoint out")
        trained = train_baseline(name, preset)
    elif checkpoint is None:
        raise BenchmarkError(f"baseline {name!r} predicts from trained weights: give --checkpoint (a best.pt or a "
                             "run folder, e.g. runs/<name>/<preset>-seed<seed>-<fingerprint>)")
    else:
        trained = load_trained(name, checkpoint, device)
    if dataset is None and data_dir is None:
        data_dir = default_data_dir()
    data = dataset if dataset is not None else open_split(data_dir, split, trained.spec.needs_raster)
    metadata = {"method": name, "preset": trained.preset, "seed": trained.seed, "package_version": package_version(),
                **({"checkpoint": str(checkpoint)} if checkpoint is not None else {})}
    prediction = predict_dataset(trained.predictor(device), data, batch_size=batch_size, metadata=metadata)
    path = write_submission(prediction, out, pb=pb) if out is not None else None
    return PredictResult(prediction, _score(prediction, data_dir if dataset is None else None, split), path)
