"""Request keys ``(scene_id, track_id)``: uniqueness, matching against ground truth, and the
problem collector the checkers share."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from benchmark.errors import Problem
from benchmark.formats.types import GroundTruth

KeyOf = Callable[[int], tuple[str, int]]


class ProblemList:
    """Collects the problems of one input, in the order found."""

    def __init__(self, initial: tuple[Problem, ...] = ()) -> None:
        self.problems: list[Problem] = list(initial)

    def add(self, problem: Problem) -> None:
        self.problems.append(problem)

    def array(self, kind: str, message: str) -> None:
        self.add(Problem(kind, message))


def check_keys(scene_id: np.ndarray, track_id: np.ndarray, key, found: ProblemList) -> None:
    """Empty scene ids, negative or oversized track ids, duplicate keys: one problem each."""
    for i in np.flatnonzero(scene_id == ""):
        found.add(Problem("empty_scene_id", "scene_id must be a non-empty string", key(i)))
    if track_id.dtype.kind == "i":
        for i in np.flatnonzero(track_id < 0):
            found.add(Problem("track_id", f"track_id must be >= 0; got {int(track_id[i])}", key(i)))
    elif track_id.dtype.kind == "u":
        for i in np.flatnonzero(track_id > np.iinfo(np.int64).max):
            found.add(Problem("track_id", f"track_id must fit in int64; got {int(track_id[i])}", key(i)))
    frame = pd.DataFrame({"scene_id": scene_id, "track_id": track_id})
    repeated = frame[frame.duplicated(keep=False)]
    if len(repeated):
        for (scene, track), count in repeated.value_counts(sort=False).items():
            found.add(Problem("duplicate_key", f"request appears {count} times", (str(scene), int(track))))


def match_keys(scene_id: np.ndarray, track_id: np.ndarray, ground_truth: GroundTruth, key, found: ProblemList) -> np.ndarray:
    """Row of the submission for each ground-truth request (-1 where missing); records problems.

    Returns:
        (N_gt,) int64 submission row index per ground-truth request.
    """
    gt_index = pd.MultiIndex.from_arrays([ground_truth.scene_id, ground_truth.track_id.astype(np.int64)])
    sub_index = pd.MultiIndex.from_arrays([scene_id, track_id.astype(np.int64)])
    position = gt_index.get_indexer(sub_index)  # the ground truth's keys are unique
    for i in np.flatnonzero(position < 0):
        found.add(Problem("unknown_key", f"request is not in the ground truth {ground_truth.source}", key(i)))
    row = np.full(ground_truth.n, -1, dtype=np.int64)
    hit = position >= 0
    row[position[hit]] = np.flatnonzero(hit)
    for j in np.flatnonzero(row < 0):
        found.add(
            Problem(
                "missing_key",
                "request of the ground truth is missing from the submission",
                (str(ground_truth.scene_id[j]), int(ground_truth.track_id[j])),
            )
        )
    return row
