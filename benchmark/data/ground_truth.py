"""Ground truth of a split: the observed futures of its valid requests, in their agent frames."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from benchmark.data.arrays import FUTURE_STEPS
from benchmark.data.errors import SceneError
from benchmark.data.index import parallel_map
from benchmark.data.requests import extract_request
from benchmark.data.scene_io import read_scene_arrays
from benchmark.data.splits import RequestIndex, open_split
from benchmark.errors import InvalidInputError
from benchmark.formats.types import GroundTruth

NO_FUTURE = "no_future"


def _futures(jobs: list[tuple[str, np.ndarray]]) -> list[np.ndarray]:
    out = []
    for path, track_ids in jobs:
        arrays = read_scene_arrays(path)
        try:
            out.append(np.stack([extract_request(arrays, int(t)).ground_truth for t in track_ids]))
        except SceneError as error:
            raise error.at(path) from None
    return out


def index_ground_truth(index: RequestIndex, *, skip_invalid: bool = False, workers: int | None = None) -> GroundTruth:
    """Ground truth of the requests of ``index``.

    Args:
        index: the requests (:func:`~benchmark.data.splits.open_split`).
        skip_invalid: leave out scenes without futures (counted in ``metadata["skipped"]``) instead of raising.
        workers: processes reading scenes (default: one per CPU).

    Returns:
        :class:`~benchmark.formats.GroundTruth` with trajectory (N, 25, 2) float64 metres in each
        request's agent frame, ``is_ood`` and the tag columns of :meth:`RequestIndex.request_tags`.

    Raises:
        InvalidInputError: scenes of the split have no futures (a copy whose futures were held back),
            listing them, and not ``skip_invalid``.
    """
    skipped = dict(index.skipped)
    missing = np.flatnonzero(~index.has_future & np.isin(np.arange(index.num_scenes), index.request_scene))
    if missing.size:
        if not skip_invalid:
            problems = [
                SceneError(NO_FUTURE, "scene has no future steps, so no ground truth", path=index.scene_file[s],
                           scene_id=str(index.scene_id[s])).problem()
                for s in missing
            ]
            raise InvalidInputError(f"{index.root} split {index.split!r}", problems)
        skipped[NO_FUTURE] = skipped.get(NO_FUTURE, 0) + int(missing.size)
        index = index.select(index.has_future)
    scenes, starts = np.unique(index.request_scene, return_index=True)
    bounds = np.append(starts, index.n)
    jobs = [(str(index.scene_path(s)), index.track_id[bounds[i] : bounds[i + 1]]) for i, s in enumerate(scenes)]
    parts = list(parallel_map(_futures, jobs, workers, chunk=64))
    trajectory = np.concatenate(parts) if parts else np.zeros((0, FUTURE_STEPS, 2))
    return GroundTruth(
        scene_id=index.request_scene_id.astype(str),
        track_id=index.track_id.astype(np.int64),
        trajectory=trajectory.astype(np.float64),
        is_ood=index.is_ood.astype(bool),
        tags=index.request_tags(),
        metadata={"dataset": str(index.root), "split": index.split, "num_scenes": index.num_scenes,
                  "skipped": skipped},
    )


def ground_truth_for(
    dataset_dir: str | os.PathLike[str],
    split: str,
    *,
    skip_invalid: bool = False,
    workers: int | None = None,
    cache: bool = True,
) -> GroundTruth:
    """Ground truth of a named split of a dataset folder (``eval``, ``dev_shifted``, ...).

    See :func:`index_ground_truth`; ``skip_invalid`` also leaves out unusable scenes and requests
    found while indexing.
    """
    index = open_split(Path(dataset_dir), split, skip_invalid=skip_invalid, cache=cache, workers=workers)
    return index_ground_truth(index, skip_invalid=skip_invalid, workers=workers)
