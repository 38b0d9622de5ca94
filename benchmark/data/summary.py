"""What a dataset folder holds: scenes and requests per folder, per named split and per tag."""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from benchmark.data.arrays import SCENE_TAG_FIELDS, TRAJECTORY_TAGS
from benchmark.data.folders import folder_names
from benchmark.data.index import load_folder_index
from benchmark.data.splits import SPLITS, is_partitioned, open_split
from benchmark.errors import BenchmarkError


@dataclass(frozen=True)
class FolderSummary:
    """One ``<folder>_pb``: scenes, usable scenes, valid requests, and what was skipped per reason."""

    folder: str
    scenes: int
    usable_scenes: int
    requests: int
    skipped: dict[str, int]


@dataclass(frozen=True)
class SplitSummary:
    """One named split: scenes, valid requests, and how many of them are shifted (is_ood).

    ``ood_requests`` is None where the folder's tags carry no partition field (a public challenge
    copy): the split then holds all of the folder's scenes and which are shifted is unknown.
    """

    split: str
    scenes: int
    requests: int
    ood_requests: int | None


@dataclass(frozen=True)
class DatasetSummary:
    """Counts of a dataset root.

    Attributes:
        root: the dataset folder.
        folders: one row per scene folder.
        splits: one row per canonical split whose folder exists; a folder without partition tags
            lists only the unions (``dev``, ``eval``), each holding the whole folder.
        scene_tags: tag field -> enum name -> (scenes, requests), over all folders.
        trajectory_tags: tag name -> requests having it, over all folders.
    """

    root: Path
    folders: list[FolderSummary]
    splits: list[SplitSummary]
    scene_tags: dict[str, dict[str, tuple[int, int]]] = field(default_factory=dict)
    trajectory_tags: dict[str, int] = field(default_factory=dict)


def summarize(
    root: str | os.PathLike[str], *, skip_invalid: bool = False, workers: int | None = None
) -> DatasetSummary:
    """Index every folder of ``root`` (cached) and count scenes and requests.

    Raises:
        BenchmarkError: no ``<folder>_pb`` under ``root``.
        InvalidInputError: unusable scenes or requests and not ``skip_invalid``.
    """
    root = Path(root)
    names = folder_names(root)
    if not names:
        raise BenchmarkError(f"{root} has no scene folder (<split>_pb/); is it a Shifts dataset folder?")
    folders, scene_tags, traj = [], {k: Counter() for k in SCENE_TAG_FIELDS}, Counter()
    req_tags = {k: Counter() for k in SCENE_TAG_FIELDS}
    partitioned = {}
    for name in names:
        index = load_folder_index(root, name, skip_invalid=skip_invalid, workers=workers)
        partitioned[name] = is_partitioned(index.tags)
        folders.append(FolderSummary(name, int(index.files.shape[0]), int(index.usable.sum()),
                                     int(index.track_id.shape[0]), index.skipped))
        for k in SCENE_TAG_FIELDS:
            scene_tags[k].update(index.tags[k].tolist())
            req_tags[k].update(index.tags[k][index.request_scene].tolist())
        traj.update(dict(zip(TRAJECTORY_TAGS, index.trajectory_tags.sum(axis=0).tolist())))
    splits = []
    for split, parts in SPLITS.items():
        folder = parts[0].folder
        if folder not in names:
            continue
        if partitioned[folder] or len({p.is_ood for p in parts}) == 2:  # without partition tags: the unions
            r = open_split(root, split, skip_invalid=skip_invalid, workers=workers)
            splits.append(SplitSummary(split, r.num_scenes, r.n, int(np.sum(r.is_ood)) if partitioned[folder]
                                       else None))
    return DatasetSummary(
        root=root, folders=folders, splits=splits,
        scene_tags={k: {v: (scene_tags[k][v], req_tags[k][v]) for v in sorted(scene_tags[k])}
                    for k in SCENE_TAG_FIELDS},
        trajectory_tags={t: int(traj[t]) for t in TRAJECTORY_TAGS},
    )
