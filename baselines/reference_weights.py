"""Reference weights: the trained members of the reference entries, shipped with the package.

``baselines/weights/<name>-<preset>.pt`` holds the ``best.pt`` model states of a reference entry (one
per ensemble member) with what identifies their training: the baseline, preset, seed, the full config
and a digest of the training split's contents (:func:`content_digest`: the bytes of every scene file
and the tags file, not their dates, so that the deterministic simulation of the default benchmark on
another machine matches). :func:`find_reference` returns them only when all of these match the run
asked for; ``bench run-baseline`` then predicts with them instead of training (``--retrain`` trains),
and ``bench predict NAME`` without ``--checkpoint`` uses the default preset's weights on any folder.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmark.errors import BenchmarkError
from benchmark.io import atomic_path, atomic_write_text

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
FORMAT = 1


@dataclass(frozen=True)
class ReferenceWeights:
    """One shipped reference entry.

    Attributes:
        path: its file.
        baseline, preset, seed: what it is.
        config: the full config (``config_to_dict``).
        train_digest: :func:`content_digest` of the training split it was trained on.
        train_seconds: its training time, all members.
        best_epochs: per member, the 1-based epoch of its weights (chosen by dev R-AUC cNLL).
        members: the members' model states.
    """

    path: Path
    baseline: str
    preset: str
    seed: int
    config: dict[str, Any]
    train_digest: str
    train_seconds: float
    best_epochs: list[int]
    members: list[dict[str, torch.Tensor]]


def weights_path(name: str, preset: str, root: str | os.PathLike[str] | None = None) -> Path:
    """Where the reference weights of ``name`` at ``preset`` are (whether or not they exist)."""
    return Path(root or WEIGHTS_DIR) / f"{name}-{preset}.pt"


def content_digest(index: Any) -> str:
    """sha256 over a split's scene files (names and bytes), its scene tags and its requests (a
    :class:`benchmark.data.splits.RequestIndex`), cached in ``<root>/.bench-cache/<split>.content.json``
    under the index's own fingerprint (names, sizes and dates), so that it is read, not recomputed."""
    root = Path(index.root)
    cache = root / ".bench-cache" / f"{index.split}.content.json"
    try:
        found = json.loads(cache.read_text(encoding="utf-8"))
        if found.get("fingerprint") == index.fingerprint:
            return str(found["digest"])
    except (OSError, ValueError, KeyError, AttributeError):
        pass
    digest = hashlib.sha256(f"{index.split}\n".encode())
    for name in index.scene_file:
        digest.update(str(name).encode() + b"\0")
        digest.update(hashlib.sha256((root / str(name)).read_bytes()).digest())
    for field in sorted(index.scene_tags):
        digest.update(field.encode() + b"\0" + "\n".join(map(str, index.scene_tags[field])).encode())
    digest.update(np.ascontiguousarray(index.request_scene, np.int64).tobytes())
    digest.update(np.ascontiguousarray(index.track_id, np.int64).tobytes())
    value = digest.hexdigest()
    try:
        atomic_write_text(cache, json.dumps({"fingerprint": index.fingerprint, "digest": value}))
    except OSError:  # a read-only dataset folder: computed again next time
        pass
    return value


def save_reference(trained: Any, train_digest: str, root: str | os.PathLike[str] | None = None) -> Path:
    """Write a trained baseline's members as its preset's reference weights (atomically)."""
    from baselines.registry import config_to_dict

    path = weights_path(trained.spec.name, trained.preset, root)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": FORMAT, "baseline": trained.spec.name, "preset": trained.preset, "seed": trained.seed,
               "config": config_to_dict(trained.config), "train_digest": train_digest,
               "train_seconds": float(trained.train_seconds), "best_epochs": list(trained.best_epochs),
               "members": [{k: v.detach().cpu().clone() for k, v in m.state_dict().items()} for m in trained.members]}
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return path


def read_reference(name: str, preset: str, root: str | os.PathLike[str] | None = None) -> ReferenceWeights | None:
    """The reference weights of ``name`` at ``preset``, or None when none are shipped.

    Raises:
        BenchmarkError: the file is there but cannot be read as reference weights.
    """
    path = weights_path(name, preset, root)
    if not path.is_file():
        return None
    try:
        doc = torch.load(path, map_location="cpu", weights_only=True)
        if doc.get("format") != FORMAT:
            raise ValueError(f"format {doc.get('format')!r}, expected {FORMAT}")
        return ReferenceWeights(path, doc["baseline"], doc["preset"], int(doc["seed"]), doc["config"],
                                doc["train_digest"], float(doc["train_seconds"]), list(doc["best_epochs"]),
                                list(doc["members"]))
    except Exception as error:  # noqa: BLE001 (torch raises many kinds on a damaged file)
        raise BenchmarkError(f"{path}: not readable as reference weights ({error}); delete it or train with "
                             "--retrain") from None


def find_reference(name: str, preset: str, seed: int, config: dict[str, Any], train_digest: str | None,
                   root: str | os.PathLike[str] | None = None) -> ReferenceWeights | None:
    """The shipped weights when they are those of this run: the same baseline, preset, seed, config and
    (unless ``train_digest`` is None) training data; else None."""
    found = read_reference(name, preset, root)
    if found is None or found.baseline != name or found.seed != seed or found.config != config:
        return None
    if train_digest is not None and found.train_digest != train_digest:
        return None
    return found


def required_reference(name: str, preset: str, seed: int, config: dict[str, Any],
                       data_dir: Any) -> ReferenceWeights:
    """The shipped weights of ``name`` at ``preset`` with this config and seed, for predicting ``data_dir``,
    a folder without a train split (any training data: they were trained on the default benchmark).

    Raises:
        BenchmarkError: none are shipped, or they are of another config or seed.
    """
    found = find_reference(name, preset, seed, config, None)
    if found is None:
        what = ("no reference weights of this preset are shipped" if read_reference(name, preset) is None else
                "the shipped reference weights are of another config or seed (--epochs and --seed must be the preset's)")
        raise BenchmarkError(f"{data_dir} has no train split to train {name} on, and {what}; train on a folder "
                             f"with one and predict here with bench predict {name} --checkpoint RUN_DIR --data {data_dir}")
    return found


def has_train_split(data_dir: Any) -> bool:
    """Whether a folder has a train split (a missing folder is left to the split reader to name)."""
    from benchmark.data.folders import folder_names

    return not Path(data_dir).is_dir() or "train" in folder_names(data_dir)


def prediction_folders(data_dir: Any) -> tuple[str | None, str | None]:
    """What a folder without a train split is predicted on: its development and evaluation folders, whole
    (None where it has no such folder).

    Raises:
        BenchmarkError: it has neither.
    """
    from benchmark.data.folders import folder_names

    found = folder_names(data_dir)
    if not {"development", "evaluation"} & set(found):
        raise BenchmarkError(f"{data_dir}: no train, development or evaluation folder (found: "
                             f"{', '.join(found) or 'no <split>_pb folder'}); nothing to train on or predict")
    dev, evaluation = (n if n in found else None for n in ("development", "evaluation"))
    return dev, evaluation
