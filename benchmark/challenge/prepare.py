"""Challenge workflow: publish a split's scenes without their futures and keep the ground truth private.

``prepare_challenge`` reads a Shifts dataset folder (``<root>/<folder>_pb/<shard>/<scene>.pb`` and
``<root>/<folder>_tags.txt``), computes the ground truth of the split with the data layer *before*
anything is removed, and writes a public copy of the split with ``future_vehicle_tracks``,
``future_pedestrian_tracks`` and ``future_ego_track`` cleared in every scene. The folder layout, file
names and the tags file are kept, so participants read the public folder with the usual tools.

Two rules keep a participant's view and the scorer's in agreement:

- Only scored requests are published: each public scene lists in ``prediction_requests`` exactly the
  requests of the ground truth, so a participant predicts every scored request and nothing else
  (validity of a request depends on its future, which the public copy no longer has).
- Requests whose track is absent at the prediction time (past step -1) are left out of both the
  public requests and the ground truth: their agent frame is interpolated towards the first future
  step (a quirk of the official code), which a participant without the future cannot reproduce.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from benchmark.errors import BenchmarkError
from benchmark.formats import GroundTruth, shifts_pb2

FUTURE_FIELDS = ("future_vehicle_tracks", "future_pedestrian_tracks", "future_ego_track")


@dataclass(frozen=True)
class ChallengeSummary:
    """What ``prepare_challenge`` wrote.

    Attributes:
        public_dir: the public dataset folder (scenes without futures, tags file).
        ground_truth_path: the private ground-truth file.
        n_scenes: scene files published.
        n_requests: requests published and scored.
        n_left_out: valid requests left out because their track is absent at the prediction time.
    """

    public_dir: Path
    ground_truth_path: Path
    n_scenes: int
    n_requests: int
    n_left_out: int


def split_folders(split: str) -> list[str]:
    """Scene folders a split reads: ``["evaluation"]`` for ``eval``; any other name is a folder itself."""
    from benchmark.data import SPLITS

    return list(dict.fromkeys(part.folder for part in SPLITS[split])) if split in SPLITS else [split]


def strip_future(scene: shifts_pb2.Scene, keep_tracks: set[int]) -> shifts_pb2.Scene:
    """A copy of ``scene`` with every future field cleared and only ``keep_tracks`` requested.

    Args:
        scene: a full scene (not modified).
        keep_tracks: track ids whose prediction requests stay (with their trajectory tags).
    """
    public = shifts_pb2.Scene()
    public.CopyFrom(scene)
    for name in FUTURE_FIELDS:
        public.ClearField(name)
    kept = [r for r in scene.prediction_requests if r.track_id in keep_tracks]
    del public.prediction_requests[:]
    public.prediction_requests.extend(kept)
    return public


def _present_at_prediction_time(scene: shifts_pb2.Scene) -> set[int]:
    return {t.track_id for t in scene.past_vehicle_tracks[-1].tracks} if scene.past_vehicle_tracks else set()


def _subset(gt: GroundTruth, keep: np.ndarray) -> GroundTruth:
    return replace(gt, scene_id=gt.scene_id[keep], track_id=gt.track_id[keep], trajectory=gt.trajectory[keep],
                   is_ood=gt.is_ood[keep], tags={k: np.asarray(v)[keep] for k, v in gt.tags.items()})


def _check_destinations(dataset: Path, public_dir: Path, ground_truth_path: Path) -> None:
    public, gt = public_dir.resolve(), ground_truth_path.resolve()
    if public == dataset.resolve() or dataset.resolve() in public.parents:
        raise BenchmarkError(f"public folder {str(public_dir)!r} must lie outside the dataset {str(dataset)!r}")
    if public in gt.parents:
        raise BenchmarkError(
            f"the ground truth {str(ground_truth_path)!r} would be published inside {str(public_dir)!r}; "
            "write it outside the public folder")
    if public_dir.exists() and any(public_dir.iterdir()):
        raise BenchmarkError(f"public folder {str(public_dir)!r} is not empty; expected a new or empty folder")


def _publish_folder(dataset: Path, folder: str, public_dir: Path, scored: dict[str, set[int]]) -> int:
    """Write ``<public>/<folder>_pb`` (scenes without futures, only scored requests) and the tags file.

    The scenes go to a temporary folder renamed into place when all are written, so the public folder
    never holds a partial split. Returns the number of scene files.
    """
    from benchmark.data.folders import list_scene_files, split_dir, tags_path
    from benchmark.data.scene_io import read_scene

    files = list_scene_files(dataset, folder)
    final = split_dir(public_dir, folder)
    public_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", dir=public_dir))
    tmp.chmod(0o755)
    try:
        for rel, _, _ in files:
            scene = read_scene(dataset / rel)
            target = tmp / Path(rel).relative_to(final.name)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(strip_future(scene, scored.get(scene.id, set())).SerializeToString())
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if tags_path(dataset, folder).is_file():
        shutil.copyfile(tags_path(dataset, folder), tags_path(public_dir, folder))
    return len(files)


def prepare_challenge(dataset: str | Path, public_dir: str | Path, ground_truth_path: str | Path, *,
                      split: str = "eval") -> ChallengeSummary:
    """Write the public (future-less) copy of ``split`` and its private ground truth.

    Args:
        dataset: the Shifts dataset folder.
        public_dir: a new or empty folder, outside ``dataset``, for the public copy.
        ground_truth_path: where the ground truth is written (outside ``public_dir``).
        split: a named split of :mod:`benchmark.data.splits` (``"eval"``: the evaluation folder's
            in-distribution and shifted scenes) or a folder name; every scene of its folders is
            published, requests only where the split scores them.

    Returns:
        What was written.

    Raises:
        BenchmarkError: a destination is unsafe, the split is missing, or it has no scorable request.
    """
    from benchmark.data import ground_truth_for, read_scene
    from benchmark.data.folders import list_scene_files
    from benchmark.formats import save_ground_truth

    dataset, public_dir, ground_truth_path = Path(dataset), Path(public_dir), Path(ground_truth_path)
    _check_destinations(dataset, public_dir, ground_truth_path)
    gt = ground_truth_for(dataset, split)  # computed from the full scenes, before anything is removed
    requested: dict[str, set[int]] = {}
    for s, t in zip(gt.scene_id, gt.track_id, strict=True):
        requested.setdefault(str(s), set()).add(int(t))
    scored: dict[str, set[int]] = {}
    for folder in split_folders(split):
        for rel, _, _ in list_scene_files(dataset, folder):
            scene = read_scene(dataset / rel)
            if scene.id in requested:
                scored[scene.id] = requested[scene.id] & _present_at_prediction_time(scene)
    keep = np.array([int(t) in scored.get(str(s), set()) for s, t in zip(gt.scene_id, gt.track_id, strict=True)],
                    dtype=bool)
    if not keep.any():
        raise BenchmarkError(f"split {split!r} of {str(dataset)!r} has no request to score")
    n_scenes = sum(_publish_folder(dataset, folder, public_dir, scored) for folder in split_folders(split))
    save_ground_truth(_subset(gt, keep), ground_truth_path)
    return ChallengeSummary(public_dir, ground_truth_path, n_scenes, int(keep.sum()), int((~keep).sum()))
