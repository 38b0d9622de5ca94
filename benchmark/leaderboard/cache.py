"""A content-addressed cache of scored submissions.

A submission is scored once per (submission bytes, ground-truth bytes, scoring config, scoring code):
the cache key is the sha256 of both files' hashes, the config, the harness version, the cache's own
version (:data:`CACHE_VERSION`) and a digest of the sources of every module that computes a number the
entry keeps (:data:`SCORING_SOURCES`, :func:`scoring_code_digest`). Editing either file, changing the
seed or the number of resamples, upgrading the harness, editing a metric or pulling a fix of the scorer
on an editable install gives a new key, and the entry is scored again (an entry of other code is never
read). An entry is a folder ``<cache>/<key>/`` with
``result.json`` (the evaluation, ``EvaluationResult.to_json_dict()``),
``per_request.npz`` (the per-request table, see :func:`table_arrays`) and, when the scoring kept them,
``replicates.npz`` (bootstrap replicates by subset); the record also keeps the submission's metadata so
that a cached entry is shown without reading the submission again. All are written atomically and
``result.json`` last, so a folder without it is ignored and overwritten. Only NumPy writes them: the
cache works on a plain install, without pyarrow.

Runs may share a cache: :meth:`ScoreCache.get_or_score` scores a key in one process at a time (a
``flock`` on ``<cache>/<key>/.lock``); a second run that wants the same entry waits for the first, says
so, and reads the entry it wrote.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmark.io import atomic_path, atomic_write_text, exclusive_lock
from benchmark.provenance import SCHEMA_VERSION, package_version, source_digest
from benchmark.results import EvaluationResult

log = logging.getLogger(__name__)

DEFAULT_CACHE_DIR = Path(".bench-cache")
TABLE_FILE = "per_request.npz"
KEY_COLUMNS = ["scene_id", "track_id"]  # the per-request table's index, stored as its first columns
# of an entry's layout and of how its numbers were computed; 2: scenes coded in sorted order in every
# resample (the evaluation coded them in order of first appearance before); 3: the Waymo, calibration,
# energy-score and OOD PR-AUC extensions
CACHE_VERSION = 3
LOCK_FILE = ".lock"  # in an entry's folder: held while that entry is scored
# the sources (under the benchmark package) of every module that computes a number an entry keeps: reading
# and checking both files, the per-request metrics, aggregates, intervals and replicates, the result's JSON
# form, and what the entry stores
SCORING_SOURCES = ("formats", "metrics", "evaluate.py", "results.py", "json_values.py", "leaderboard/cache.py",
                   "leaderboard/entries.py")


@cache
def scoring_code_digest() -> str:
    """Hex sha256 of the :data:`SCORING_SOURCES` this process runs (read once: the code does not change
    while it runs)."""
    return source_digest(Path(__file__).resolve().parents[1], SCORING_SOURCES)


def cache_key(submission_sha256: str, ground_truth_sha256: str, config: Mapping[str, Any]) -> str:
    """The key of one scoring: sha256 over both content hashes, the config, the harness version and the
    digest of the scoring code.

    Args:
        submission_sha256: hex sha256 of the submission file.
        ground_truth_sha256: hex sha256 of the ground-truth file.
        config: the scoring configuration (JSON-able); keys are sorted before hashing.
    """
    material = json.dumps(
        {
            "submission": submission_sha256,
            "ground_truth": ground_truth_sha256,
            "config": config,
            "package_version": package_version(),
            "schema_version": SCHEMA_VERSION,
            "cache_version": CACHE_VERSION,
            "scoring_code": scoring_code_digest(),
        },
        sort_keys=True,
    )
    return hashlib.sha256(material.encode("utf-8")).hexdigest()


def table_arrays(table: pd.DataFrame) -> dict[str, np.ndarray]:
    """A frame as plain NumPy arrays that ``np.load(..., allow_pickle=False)`` reads back.

    ``columns`` holds the column names in order; a numeric or bool column ``i`` is ``c<i>``; any other
    column (text) is ``c<i>_codes`` (int64 index into its distinct values, -1 where missing) and
    ``c<i>_values`` (the distinct values as text), which keeps repeated scene ids and tags small.
    """
    arrays = {"columns": np.array([str(c) for c in table.columns], dtype=str)}
    for i, name in enumerate(table.columns):
        column = table[name]
        if isinstance(column.dtype, np.dtype) and column.dtype.kind in "biuf":
            arrays[f"c{i}"] = column.to_numpy()
        else:
            codes, values = pd.factorize(column, use_na_sentinel=True)
            arrays[f"c{i}_codes"] = codes.astype(np.int64)
            arrays[f"c{i}_values"] = np.asarray([str(v) for v in values], dtype=str)
    return arrays


def table_from_arrays(arrays: Mapping[str, np.ndarray]) -> pd.DataFrame:
    """The frame of :func:`table_arrays` (text columns as ``str``, missing text as None)."""
    columns = {}
    for i, name in enumerate(arrays["columns"].tolist()):
        if f"c{i}" in arrays:
            columns[name] = arrays[f"c{i}"]
        else:
            codes, values = arrays[f"c{i}_codes"], arrays[f"c{i}_values"].astype(object)
            text = values[np.clip(codes, 0, None)] if len(values) else np.full(len(codes), None, dtype=object)
            text[codes < 0] = None
            columns[name] = pd.array(text, dtype="str")
    return pd.DataFrame(columns)


@dataclass(frozen=True)
class CachedScore:
    """What the cache holds for one scoring.

    Attributes:
        result: the evaluation, its per-request table included (read back: without the bootstrap
            replicates of its subsets, see :meth:`EvaluationResult.from_json_dict`).
        metadata: the submission's own metadata (JSON-able, untrusted text).
        replicates: name -> float64 array kept with the entry (the leaderboard's R-AUC cNLL replicates by
            subset), or None.
    """

    result: EvaluationResult
    metadata: dict[str, Any]
    replicates: Mapping[str, np.ndarray] | None = None


class ScoreCache:
    """Read and write scored submissions under ``root``.

    Args:
        root: the cache folder; created on the first write.
    """

    def __init__(self, root: str | Path = DEFAULT_CACHE_DIR) -> None:
        self.root = Path(root)

    def _folder(self, key: str) -> Path:
        return self.root / key

    def get(self, key: str) -> CachedScore | None:
        """The cached score for ``key``, or None when absent or unreadable (then it is re-scored)."""
        folder = self._folder(key)
        result_path, table_path = folder / "result.json", folder / TABLE_FILE
        if not result_path.is_file() or not table_path.is_file():
            return None
        try:
            record = json.loads(result_path.read_text(encoding="utf-8"))
            with np.load(table_path, allow_pickle=False) as arrays:
                per_request = table_from_arrays(arrays).set_index(KEY_COLUMNS)
            replicates = None
            if (folder / "replicates.npz").is_file():
                with np.load(folder / "replicates.npz", allow_pickle=False) as arrays:
                    replicates = {name: arrays[name] for name in arrays.files}
            result = EvaluationResult.from_json_dict(record["result"], per_request)
            if replicates is None and result.config.n_resamples and result.config.r_auc_intervals:
                raise ValueError("its bootstrap replicates are missing")
            return CachedScore(result=result, metadata=record["metadata"], replicates=replicates)
        except (OSError, ValueError, KeyError, TypeError) as error:  # a damaged entry is a miss
            log.warning("ignoring unreadable cache entry %s: %s", folder, error)
            return None

    def put(self, key: str, score: CachedScore) -> None:
        """Store ``score`` under ``key``, the table and replicates first and the record last."""
        folder = self._folder(key)
        with atomic_path(folder / TABLE_FILE) as tmp:
            np.savez(tmp, **table_arrays(score.result.per_request.reset_index()))
        if score.replicates:
            with atomic_path(folder / "replicates.npz") as tmp:
                np.savez(tmp, **score.replicates)
        record = {"result": score.result.to_json_dict(), "metadata": score.metadata}
        atomic_write_text(folder / "result.json", json.dumps(record, indent=1, sort_keys=True, default=str))

    def get_or_score(self, key: str, score: Callable[[], CachedScore]) -> CachedScore:
        """The cached score for ``key``, or ``score()`` stored under it, one process per key at a time.

        While a process scores ``key`` it holds the entry's lock; another process asking for the same key
        waits (logging which process it waits for) and then finds the entry complete instead of scoring
        it again. Other keys are not held up.

        Raises:
            whatever ``score`` raises (nothing is stored then, and the lock is released).
        """
        def waiting(holder: str) -> None:
            log.warning("cache entry %s is being scored by %s; waiting for it", key[:12], holder)

        with exclusive_lock(self._folder(key) / LOCK_FILE, on_wait=waiting):
            hit = self.get(key)
            if hit is not None:
                return hit
            scored = score()
            self.put(key, scored)
            return scored
