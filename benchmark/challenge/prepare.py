"""Challenge workflow: publish a split's scenes without their futures and keep the ground truth private.

``prepare_challenge`` reads a Shifts dataset folder (``<root>/<folder>_pb/<shard>/<scene>.pb`` and
``<root>/<folder>_tags.txt``), computes the ground truth of the split with the data layer *before*
anything is removed, and writes a public copy of the split's folders in which only what a model can
read in a scene tells an in-distribution scene from a shifted one:

- the futures (``future_vehicle_tracks``, ``future_pedestrian_tracks``, ``future_ego_track``) and each
  request's trajectory tags (they describe the future) are cleared;
- the scene tags keep only ``keep_tags`` (none by default, never a field the canonical partition reads),
  in the scenes and in the tags file, whose lines are then ``{}``;
- every scene is moved by its own rigid motion, its track and section ids are renumbered and its id is
  a keyed hash of the original (:mod:`benchmark.challenge.anonymize`);
- the files are named by the public ids, sorted by them into shards of ``shard_size``, and written in
  that order, so names, shards, file order and write order follow nothing but the key.

The private ground truth is keyed by the public ids and keeps every tag, so a submission made on the
public copy scores directly and the per-tag report keeps track and precipitation. Its metadata holds
the key (``challenge.key``), which links public ids to original ones: it is as private as the futures.

Two rules keep a participant's view and the scorer's in agreement:

- Only scored requests are published: each public scene lists in ``prediction_requests`` exactly the
  requests of the ground truth, so a participant predicts every scored request and nothing else
  (validity of a request depends on its future, which the public copy no longer has).
- Requests whose track is absent at the prediction time (past step -1) are left out of both the
  public requests and the ground truth: their agent frame is interpolated towards the first future
  step (a quirk of the official code), which a participant without the future cannot reproduce.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Collection
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from benchmark.challenge.anonymize import anonymize_scene, public_scene_id
from benchmark.errors import BenchmarkError
from benchmark.formats import GroundTruth, shifts_pb2

FUTURE_FIELDS = ("future_vehicle_tracks", "future_pedestrian_tracks", "future_ego_track")
CHALLENGE_VERSION = 2  # of the public copy's rules; recorded in the ground truth's metadata


@dataclass(frozen=True)
class ChallengeSummary:
    """What ``prepare_challenge`` wrote.

    Attributes:
        public_dir: the public dataset folder (scenes without futures, tags file).
        ground_truth_path: the private ground-truth file.
        n_scenes: scene files published.
        n_requests: requests published and scored.
        n_left_out: valid requests left out because their track is absent at the prediction time.
        n_unturned: scenes published moved but not turned, because every turn tried would have flipped
            a request's agent frame (see :func:`~benchmark.challenge.anonymize.anonymize_scene`).
    """

    public_dir: Path
    ground_truth_path: Path
    n_scenes: int
    n_requests: int
    n_left_out: int
    n_unturned: int = 0


def split_folders(split: str) -> list[str]:
    """Scene folders a split reads: ``["evaluation"]`` for ``eval``; any other name is a folder itself."""
    from benchmark.data import SPLITS

    return list(dict.fromkeys(part.folder for part in SPLITS[split])) if split in SPLITS else [split]


def challenge_key(seed: int | None = None, split: str = "eval") -> bytes:
    """The copy's secret: 32 bytes of ``os.urandom``, or SHA-256 of ``seed`` and ``split`` for a copy made
    again byte for byte (then the seed is as secret as the key; each split gets a key of its own, so a
    development copy whose ground truth is handed out for validation tells nothing of the evaluation copy's)."""
    if seed is None:
        return os.urandom(32)
    return hashlib.sha256(f"shifts-bench challenge key\0{int(seed)}\0{split}".encode()).digest()


def public_scene(scene: shifts_pb2.Scene, keep_tracks: Collection[int], keep_tags: Collection[str] = ()
                 ) -> shifts_pb2.Scene:
    """A copy of ``scene`` without futures, with only ``keep_tracks`` requested and only ``keep_tags`` tagged.

    Args:
        scene: a scene (not modified).
        keep_tracks: track ids whose prediction requests stay, without their trajectory tags.
        keep_tags: ``SceneTags`` fields that stay; the others are cleared.
    """
    public = shifts_pb2.Scene()
    public.CopyFrom(scene)
    for name in FUTURE_FIELDS:
        public.ClearField(name)
    kept = [shifts_pb2.PredictionRequest(track_id=r.track_id) for r in scene.prediction_requests
            if r.track_id in keep_tracks]
    del public.prediction_requests[:]
    public.prediction_requests.extend(kept)
    for field in shifts_pb2.SceneTags.DESCRIPTOR.fields:
        if field.name not in keep_tags:
            public.scene_tags.ClearField(field.name)
    if not public.scene_tags.ByteSize():
        public.ClearField("scene_tags")
    return public


def _present_at_prediction_time(scene: shifts_pb2.Scene) -> set[int]:
    return {t.track_id for t in scene.past_vehicle_tracks[-1].tracks} if scene.past_vehicle_tracks else set()


def _check_options(dataset: Path, public_dir: Path, ground_truth_path: Path, keep_tags: Collection[str],
                   shard_size: int) -> None:
    from benchmark.data.arrays import SCENE_TAG_FIELDS
    from benchmark.data.splits import PARTITION_TAGS

    public, gt = public_dir.resolve(), ground_truth_path.resolve()
    if public == dataset.resolve() or dataset.resolve() in public.parents:
        raise BenchmarkError(f"public folder {str(public_dir)!r} must lie outside the dataset {str(dataset)!r}")
    if public in gt.parents:
        raise BenchmarkError(
            f"the ground truth {str(ground_truth_path)!r} would be published inside {str(public_dir)!r}; "
            "write it outside the public folder")
    if ground_truth_path.suffix.lower() != ".npz":
        raise BenchmarkError(f"the ground truth of a challenge must be .npz (it keeps the tags and the key); "
                             f"got {str(ground_truth_path)!r}")
    if public_dir.exists() and any(public_dir.iterdir()):
        raise BenchmarkError(f"public folder {str(public_dir)!r} is not empty; expected a new or empty folder")
    unknown = sorted(set(keep_tags) - set(SCENE_TAG_FIELDS))
    if unknown:
        raise BenchmarkError(f"unknown scene tag(s) {', '.join(unknown)} to keep; known: {', '.join(SCENE_TAG_FIELDS)}")
    revealing = [t for t in PARTITION_TAGS if t in keep_tags]
    if revealing:
        raise BenchmarkError(f"cannot keep {', '.join(revealing)} in the public tags: the canonical split reads "
                             "them, so they would name the shifted scenes")
    if shard_size < 1:
        raise BenchmarkError(f"shard_size must be >= 1; got {shard_size}")


def _read_folders(dataset: Path, folders: list[str], key: bytes, requested: dict[str, set[int]]
                  ) -> tuple[dict[str, list[tuple[str, str]]], dict[str, set[int]]]:
    """Read every scene once: the public layout of each folder and the scored tracks of each scene.

    Returns:
        folder -> (public id, original file relative to ``dataset``) sorted by public id; and scene id
        -> its requested tracks present at the prediction time.

    Raises:
        BenchmarkError: two scene files share an id.
    """
    from benchmark.data.folders import list_scene_files
    from benchmark.data.scene_io import read_scene

    layouts, scored = {}, {}
    for folder in folders:
        seen: dict[str, str] = {}
        for rel, _, _ in list_scene_files(dataset, folder):
            scene = read_scene(dataset / rel)
            if scene.id in seen:
                raise BenchmarkError(f"scene id {scene.id!r} is in both {seen[scene.id]} and {rel}; "
                                     "a public copy needs unique scene ids")
            seen[scene.id] = rel
            if scene.id in requested:
                scored[scene.id] = requested[scene.id] & _present_at_prediction_time(scene)
        layouts[folder] = sorted((public_scene_id(key, sid), rel) for sid, rel in seen.items())
    return layouts, scored


def _publish_folder(dataset: Path, folder: str, layout: list[tuple[str, str]], public_dir: Path, key: bytes,
                    scored: dict[str, set[int]], keep_tags: Collection[str], shard_size: int,
                    ids: dict[tuple[str, int], tuple[str, int]]) -> tuple[int, int]:
    """Write ``<public>/<folder>_pb`` in the order of ``layout`` (public id, scene file) and its tags file
    (written as :func:`~benchmark.data.folders.write_dataset_split` writes, so the public folder never
    holds a partial split); record (scene, track) -> public (scene, track) of the scored requests in
    ``ids``. Returns the number of scene files and of those left unturned.
    """
    from benchmark.data.folders import write_dataset_split
    from benchmark.data.scene_io import read_scene

    unturned = 0

    def public_scenes():
        nonlocal unturned
        for pid, rel in layout:
            scene = read_scene(dataset / rel)
            tracks = scored.get(scene.id, set())
            moved, vehicles, motion = anonymize_scene(scene, key, tracks)
            unturned += motion.theta == 0.0
            ids.update({(scene.id, t): (pid, vehicles[t]) for t in tracks})
            yield public_scene(moved, {vehicles[t] for t in tracks}, keep_tags)

    width = max(3, len(str(max(len(layout) - 1, 0) // shard_size)))
    written = write_dataset_split(public_dir, folder, public_scenes(), shard_size=shard_size,
                                  names=lambda i: layout[i][0], shard_digits=width)
    return written, unturned


def _public_ground_truth(gt: GroundTruth, ids: dict[tuple[str, int], tuple[str, int]], metadata: dict) -> GroundTruth:
    """The rows of ``gt`` in ``ids``, keyed by their public ids and sorted by them."""
    keys = list(zip(gt.scene_id.tolist(), gt.track_id.tolist(), strict=True))
    rows = [i for i, k in enumerate(keys) if k in ids]
    rows.sort(key=lambda i: ids[keys[i]])
    rows = np.array(rows, dtype=np.int64)
    return replace(
        gt, scene_id=np.array([ids[keys[i]][0] for i in rows], dtype=str),
        track_id=np.array([ids[keys[i]][1] for i in rows], dtype=np.int64), trajectory=gt.trajectory[rows],
        is_ood=gt.is_ood[rows], tags={k: np.asarray(v)[rows] for k, v in gt.tags.items()},
        metadata={**gt.metadata, "challenge": metadata})


def prepare_challenge(dataset: str | Path, public_dir: str | Path, ground_truth_path: str | Path, *,
                      split: str = "eval", seed: int | None = None, keep_tags: Collection[str] = (),
                      shard_size: int = 1000) -> ChallengeSummary:
    """Write the public (future-less, anonymised) copy of ``split`` and its private ground truth.

    Args:
        dataset: the Shifts dataset folder.
        public_dir: a new or empty folder, outside ``dataset``, for the public copy.
        ground_truth_path: where the ground truth is written (``.npz``, outside ``public_dir``).
        split: a named split of :mod:`benchmark.data.splits` (``"eval"``: the evaluation folder's
            in-distribution and shifted scenes; ``"dev"`` for a development copy) or a folder name;
            every scene of its folders is published, requests only where the split scores them.
        seed: derives the key, for a copy made again byte for byte; default a random key.
        keep_tags: scene tag fields the public copy keeps (``day_time``, ``season``, ``sun_phase``);
            ``track`` and ``precipitation`` are refused.
        shard_size: scene files per public shard folder.

    Returns:
        What was written.

    Raises:
        BenchmarkError: a destination or option is unsafe, the split is missing, or it has no
            scorable request.
    """
    from benchmark.data import ground_truth_for
    from benchmark.formats import save_ground_truth

    dataset, public_dir, ground_truth_path = Path(dataset), Path(public_dir), Path(ground_truth_path)
    _check_options(dataset, public_dir, ground_truth_path, keep_tags, shard_size)
    gt = ground_truth_for(dataset, split)  # computed from the full scenes, before anything is removed
    requested: dict[str, set[int]] = {}
    for s, t in zip(gt.scene_id, gt.track_id, strict=True):
        requested.setdefault(str(s), set()).add(int(t))
    key = challenge_key(seed, split)
    layouts, scored = _read_folders(dataset, split_folders(split), key, requested)
    if not any(scored.values()):
        raise BenchmarkError(f"split {split!r} of {str(dataset)!r} has no request to score")
    ids: dict[tuple[str, int], tuple[str, int]] = {}
    counts = [_publish_folder(dataset, folder, layout, public_dir, key, scored, keep_tags, shard_size, ids)
              for folder, layout in layouts.items()]
    n_scenes, n_unturned = (sum(c[i] for c in counts) for i in range(2))
    metadata = {"version": CHALLENGE_VERSION, "key": key.hex(), "seed": seed, "keep_tags": sorted(keep_tags),
                "shard_size": shard_size, "public_scenes": n_scenes, "unturned_scenes": n_unturned}
    public_gt = _public_ground_truth(gt, ids, metadata)
    save_ground_truth(public_gt, ground_truth_path)
    return ChallengeSummary(public_dir, ground_truth_path, n_scenes, public_gt.n, gt.n - public_gt.n, n_unturned)
