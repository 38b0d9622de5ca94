"""The index of a scene folder: every valid request, built in one pass and cached beside the data.

A request is valid when its vehicle is present in all 25 future steps (scenes without futures:
every request); the others are skipped and counted (``"incomplete_future"``). Everything that
would make a scene or a request unusable later (corrupt file, wrong step counts, a track missing at
the prediction time, tags that disagree with the tags file, ...) is found here, in one pass over
all files, so that a data loader never fails half-way through an epoch.

The cache is ``<root>/.bench-cache/<folder>.index.npz``; it is keyed by a fingerprint of the names,
sizes and modification times of the scene files and the tags file, and rebuilt when any changes.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import numpy as np

from benchmark.data.arrays import (
    NUM_STEPS, SCENE_TAG_FIELDS, TRAJECTORY_TAGS, check_steps, request_tags, scene_tags_dict, track_grid,
)
from benchmark.data.errors import SceneError
from benchmark.data.folders import list_scene_files, read_tags_file, tags_path
from benchmark.data.requests import FOUND, future_complete, latest_step, latest_steps
from benchmark.data.scene_io import read_scene
from benchmark.errors import InvalidInputError, Problem
from benchmark.io import atomic_path
from benchmark.pools import process_pool

log = logging.getLogger(__name__)

INDEX_VERSION = 1
CACHE_DIR = ".bench-cache"
INCOMPLETE_FUTURE = "incomplete_future"
T = TypeVar("T")
R = TypeVar("R")


@dataclass(frozen=True, eq=False)
class FolderIndex:
    """All scenes of one folder and their valid requests.

    Attributes:
        root: dataset root.
        folder: folder name (``development`` for ``development_pb``).
        fingerprint: hash of the file names, sizes and mtimes the index was built from.
        files: (S,) str scene file paths relative to ``root``, in canonical order.
        scene_id: (S,) str ('' for an unreadable scene).
        tags: tag field -> (S,) str enum names, from the tags file.
        has_future: (S,) bool.
        usable: (S,) bool, False for scenes with a scene-level problem (they have no requests).
        request_scene: (N,) int64 row of each valid request's scene.
        track_id: (N,) int64.
        trajectory_tags: (N, 10) bool, column j = ``TRAJECTORY_TAGS[j]``.
        incomplete_future: requests skipped because their vehicle leaves before the horizon.
        problems: every problem found, in file order; scenes and requests concerned are left out.
    """

    root: Path
    folder: str
    fingerprint: str
    files: np.ndarray
    scene_id: np.ndarray
    tags: dict[str, np.ndarray]
    has_future: np.ndarray
    usable: np.ndarray
    request_scene: np.ndarray
    track_id: np.ndarray
    trajectory_tags: np.ndarray
    incomplete_future: int
    problems: tuple[Problem, ...] = field(default_factory=tuple)

    @property
    def skipped(self) -> dict[str, int]:
        """Skipped requests or scenes per reason (``incomplete_future`` and each problem kind)."""
        counts = {INCOMPLETE_FUTURE: self.incomplete_future} if self.incomplete_future else {}
        counts.update(Counter(p.kind for p in self.problems))
        return counts


def fingerprint(root: Path, folder: str, files: Sequence[tuple[str, int, int]]) -> str:
    """sha256 over the (name, size, mtime) of every scene file and of the tags file."""
    digest = hashlib.sha256(f"v{INDEX_VERSION}\n".encode())
    for name, size, mtime in files:
        digest.update(f"{name}\t{size}\t{mtime}\n".encode())
    tags = tags_path(root, folder)
    st = tags.stat() if tags.exists() else None
    digest.update(f"tags\t{st.st_size if st else -1}\t{st.st_mtime_ns if st else -1}\n".encode())
    return digest.hexdigest()


def parallel_map(
    fn: Callable[[list[T]], list[R]], items: Sequence[T], workers: int | None, chunk: int = 256
) -> Iterator[R]:
    """``fn`` over chunks of ``items`` in ``workers`` processes (in this one for 0/1); results in order."""
    chunks = [list(items[i : i + chunk]) for i in range(0, len(items), chunk)]
    if workers is None:
        workers = os.cpu_count() or 1
    if workers <= 1 or len(chunks) <= 1:
        for c in chunks:
            yield from fn(c)
        return
    with process_pool(min(workers, len(chunks))) as pool:  # stopped at once on an error or Ctrl-C
        for result in pool.map(fn, chunks):
            yield from result


def _step_ids(steps: list) -> tuple[np.ndarray, np.ndarray]:
    """(grid step, track id) of every track in a list of per-step track lists: two (n,) int64 arrays."""
    counts = [len(step.tracks) for step in steps]
    ids = [t.track_id for step in steps for t in step.tracks]
    return np.repeat(np.arange(len(steps), dtype=np.int64), counts), np.array(ids, dtype=np.int64)


def _scan(job: tuple[str, str, dict[str, str], int]) -> tuple:
    """Summarise one scene file: (scene id, has future, usable, track ids, tags, incomplete, problems)."""
    root, rel, line_tags, line_no = job
    path = os.path.join(root, rel)
    problems: list[Problem] = []
    try:
        scene = read_scene(path)
        sid = scene.id
        check_steps(scene, sid)
        own = scene_tags_dict(scene.scene_tags, sid)
        # a scene that carries no tags of its own takes the tags file's; one that does must agree
        if scene.scene_tags.ByteSize() and own != line_tags:
            differ = ", ".join(f"{k}: {own[k]} vs {line_tags[k]}" for k in SCENE_TAG_FIELDS if own[k] != line_tags[k])
            raise SceneError("tags_mismatch", f"scene_tags differ from line {line_no} of the tags file ({differ})",
                             scene_id=sid)
        has_future = len(scene.future_vehicle_tracks) > 0
        steps, track_ids = _step_ids(list(scene.past_vehicle_tracks) + list(scene.future_vehicle_tracks))
        ids, rows = track_grid(steps, track_ids, sid, "vehicle")
        valid = np.zeros((ids.shape[0], NUM_STEPS), dtype=bool)
        valid[rows, steps] = True
        track_grid(*_step_ids(list(scene.past_pedestrian_tracks) + list(scene.future_pedestrian_tracks)), sid,
                   "pedestrian")
        requested = np.array([r.track_id for r in scene.prediction_requests], dtype=np.int64)
        tags = request_tags(scene.prediction_requests, sid)
    except SceneError as error:
        problems.append(error.at(rel).problem())
        return "", False, False, np.zeros(0, np.int64), np.zeros((0, len(TRAJECTORY_TAGS)), bool), 0, problems
    complete = future_complete(ids, valid, requested, has_future)
    keep = complete.copy()
    uniq, counts = np.unique(requested, return_counts=True)
    for track in uniq[counts > 1]:
        problems.append(SceneError("duplicate_request", "the scene requests this track more than once",
                                   path=rel, scene_id=sid, track_id=int(track)).problem())
        keep[requested == track] = False
    kept = np.flatnonzero(keep)
    rows_q = np.minimum(np.searchsorted(ids, requested[kept]), max(ids.shape[0] - 1, 0))
    presence = np.zeros((kept.shape[0], NUM_STEPS), dtype=bool)
    known = ids[rows_q] == requested[kept] if ids.shape[0] else np.zeros(kept.shape[0], bool)
    presence[known] = valid[rows_q[known]]  # a requested track that never appears: all False
    _, outcome = latest_steps(presence, has_future)
    for q, row in zip(kept[outcome != FOUND], presence[outcome != FOUND]):
        try:
            latest_step(row, has_future, sid, int(requested[q]))
        except SceneError as error:  # always raised here: the same rule, now with its message
            problems.append(error.at(rel).problem())
            keep[q] = False
    return sid, has_future, True, requested[keep], tags[keep], int((~complete).sum()), problems


def _scan_chunk(jobs: list) -> list:
    return [_scan(job) for job in jobs]


def build_folder_index(root: str | os.PathLike[str], folder: str, *, workers: int | None = None) -> FolderIndex:
    """Scan every scene file of ``<root>/<folder>_pb`` (in ``workers`` processes) into a :class:`FolderIndex`.

    Problems are recorded, not raised; :func:`load_folder_index` decides what to do with them.

    Raises:
        SceneError: the tags file is missing, has the wrong line count or a bad line.
        BenchmarkError: the folder is missing or malformed.
    """
    root = Path(root)
    files = list_scene_files(root, folder)
    tags = read_tags_file(root, folder, len(files))
    jobs = [(str(root), name, line, i + 1) for i, ((name, _, _), line) in enumerate(zip(files, tags))]
    results = list(parallel_map(_scan_chunk, jobs, workers))
    n_req = [r[3].shape[0] for r in results]
    return FolderIndex(
        root=root,
        folder=folder,
        fingerprint=fingerprint(root, folder, files),
        files=np.array([f[0] for f in files], dtype=str),
        scene_id=np.array([r[0] for r in results], dtype=str),
        tags={k: np.array([t[k] for t in tags], dtype=str) for k in SCENE_TAG_FIELDS},
        has_future=np.array([r[1] for r in results], dtype=bool),
        usable=np.array([r[2] for r in results], dtype=bool),
        request_scene=np.repeat(np.arange(len(results), dtype=np.int64), n_req),
        track_id=np.concatenate([r[3] for r in results]) if results else np.zeros(0, np.int64),
        trajectory_tags=(np.concatenate([r[4] for r in results]) if results
                         else np.zeros((0, len(TRAJECTORY_TAGS)), bool)),
        incomplete_future=sum(r[5] for r in results),
        problems=tuple(p for r in results for p in r[6]),
    )


def cache_path(root: str | os.PathLike[str], folder: str, cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """Where the index of ``folder`` is cached: ``<root>/.bench-cache/<folder>.index.npz`` by default."""
    return Path(cache_dir if cache_dir is not None else Path(root) / CACHE_DIR) / f"{folder}.index.npz"


def _save(index: FolderIndex, path: Path) -> None:
    arrays = {
        "version": np.array(INDEX_VERSION), "fingerprint": np.array(index.fingerprint), "files": index.files,
        "scene_id": index.scene_id, "has_future": index.has_future, "usable": index.usable,
        "request_scene": index.request_scene, "track_id": index.track_id, "trajectory_tags": index.trajectory_tags,
        "incomplete_future": np.array(index.incomplete_future),
        "problems": np.array(json.dumps([[p.kind, p.message, p.key] for p in index.problems])),
    }
    arrays.update({f"tag_{k}": v for k, v in index.tags.items()})
    with atomic_path(path) as tmp:
        np.savez(tmp, **arrays)


def _load(path: Path, root: Path, folder: str, expected: str) -> FolderIndex | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            if int(z["version"]) != INDEX_VERSION or str(z["fingerprint"]) != expected:
                return None
            problems = tuple(Problem(k, m, tuple(key) if key else None) for k, m, key in json.loads(str(z["problems"])))
            return FolderIndex(
                root=root, folder=folder, fingerprint=expected, files=z["files"], scene_id=z["scene_id"],
                tags={k: z[f"tag_{k}"] for k in SCENE_TAG_FIELDS}, has_future=z["has_future"], usable=z["usable"],
                request_scene=z["request_scene"], track_id=z["track_id"], trajectory_tags=z["trajectory_tags"],
                incomplete_future=int(z["incomplete_future"]), problems=problems,
            )
    except (OSError, KeyError, ValueError) as error:
        log.warning("ignoring unreadable index cache %s: %s", path, error)
        return None


def load_folder_index(
    root: str | os.PathLike[str],
    folder: str,
    *,
    skip_invalid: bool = False,
    cache: bool = True,
    cache_dir: str | os.PathLike[str] | None = None,
    workers: int | None = None,
) -> FolderIndex:
    """The index of a folder, from the cache when the files are unchanged, else built and cached.

    Args:
        root: dataset root.
        folder: folder name (``train``, ``development``, ``evaluation``, ...).
        skip_invalid: leave out unusable scenes and requests (counted in ``skipped``) instead of raising.
        cache: read and write the cache; a read-only root only logs a warning.
        cache_dir: where the cache lives (default ``<root>/.bench-cache``).
        workers: processes for building (default: one per CPU).

    Raises:
        InvalidInputError: some scenes or requests are unusable and ``skip_invalid`` is False; it
            lists every problem, each naming its file (and scene, track).
    """
    root = Path(root)
    index = None
    path = cache_path(root, folder, cache_dir)
    if cache and path.exists():
        index = _load(path, root, folder, fingerprint(root, folder, list_scene_files(root, folder)))
    if index is None:
        index = build_folder_index(root, folder, workers=workers)
        if cache:
            try:
                _save(index, path)
            except OSError as error:
                log.warning("cannot write index cache %s: %s", path, error)
    if index.problems and not skip_invalid:
        source = f"{root / (folder + '_pb')} (use --skip-invalid to leave these out)"
        raise InvalidInputError(source, list(index.problems))
    return index
