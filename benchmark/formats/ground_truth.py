"""Ground truth files: checked into a frozen :class:`~benchmark.formats.types.GroundTruth`.

Two formats are read and written:

- ``.npz``: ``scene_id`` (N,) unicode, ``track_id`` (N,) integer >= 0, ``trajectory`` (N, 25, 2)
  float32 or float64 (metres, agent frame; written as float64), ``is_ood`` (N,) bool, optional
  ``tag_<name>`` (N,) columns (scene tags as unicode enum names, trajectory tags as bool), optional
  ``metadata`` (0-d unicode JSON object).
- ``.pb``: the Shifts convention, a ``Submission`` message with one trajectory of weight 1 per request
  and ``is_ood`` set; coordinates are the file's doubles, unrounded. It has no place for tags or
  metadata.

Coordinates must be finite and within ``MAX_ABS_COORDINATE_M`` of the agent: the scorer squares
distances, and a position farther than that is not one a vehicle reaches in 5 s.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from benchmark.errors import InvalidInputError, Problem
from benchmark.formats.keys import ProblemList, check_keys
from benchmark.formats.limits import MAX_METADATA_CHARS
from benchmark.formats.npy import NUMERIC, TEXT, ArraySpec, Layout
from benchmark.formats.raw import RawArrays, file_format, read_npz, read_pb
from benchmark.formats.types import HORIZON_STEPS, GroundTruth
from benchmark.formats.validate import _frozen

TAG_PREFIX = "tag_"
MAX_ABS_COORDINATE_M = 1e6  # metres from the agent (1000 km); the scorer squares distances, which overflows above 1e154

# what the headers of a ground-truth .npz may declare; dtypes and shapes are then checked exactly below
GROUND_TRUTH_LAYOUT = Layout(
    "ground truth",
    {
        "scene_id": ArraySpec(("N",), TEXT, "a unicode string dtype"),
        "track_id": ArraySpec(("N",), NUMERIC, "an integer dtype (int64)"),
        "trajectory": ArraySpec(("N", HORIZON_STEPS, 2), NUMERIC, "dtype float32 or float64"),
        "is_ood": ArraySpec(("N",), NUMERIC, "dtype bool"),
        "metadata": ArraySpec((), TEXT, "a 0-d unicode array holding JSON", MAX_METADATA_CHARS),
    },
    prefix=TAG_PREFIX,
    prefixed=ArraySpec(("N",), TEXT + NUMERIC, "a unicode dtype (scene tags) or bool (trajectory tags)"),
)
_ARRAYS = tuple(GROUND_TRUTH_LAYOUT.arrays)


def read_ground_truth(path: str | os.PathLike[str]) -> GroundTruth:
    """Read and check a ground-truth file (``.npz`` or ``.pb``).

    Raises:
        UnreadableFileError: the file cannot be read at all.
        InvalidInputError: with every problem of its content.
    """
    if file_format(path) == ".npz":
        return ground_truth_from_arrays(read_npz(path, "ground truth", GROUND_TRUTH_LAYOUT))
    return ground_truth_from_arrays(_from_pb(read_pb(path, "ground truth", coord_dtype=np.float64)))


def _from_pb(raw: RawArrays) -> RawArrays:
    """The ground-truth arrays of a decoded ``Submission``, with a problem per request not in convention."""
    a, found = raw.arrays, list(raw.problems)
    count = raw.decoded.mode_counts  # modes beyond MAX_MODES are counted, not decoded
    key = lambda i: (str(a["scene_id"][i]), int(a["track_id"][i]))  # noqa: E731
    for i in np.flatnonzero(count != 1):
        found.append(
            Problem(
                "gt_modes",
                f"ground truth must have exactly one trajectory per request; got {int(count[i])} "
                "(is this a submission?)",
                key(i),
            )
        )
    one = count == 1
    weight = a["weights"][:, 0] if a["weights"].shape[1] else np.ones(len(count), dtype=np.float32)
    for i in np.flatnonzero(one & (weight != 1)):
        message = f"ground-truth trajectory must have weight 1; got {float(weight[i])!r}"
        found.append(Problem("gt_weight", message, key(i)))
    k = a["trajectories"].shape[1]
    trajectory = a["trajectories"][:, 0] if k else np.zeros((len(count), HORIZON_STEPS, 2))
    arrays = {"scene_id": a["scene_id"], "track_id": a["track_id"], "trajectory": trajectory, "is_ood": a["is_ood"]}
    return RawArrays(raw.source, arrays, tuple(found))


def ground_truth_from_arrays(raw: RawArrays | Mapping[str, Any]) -> GroundTruth:
    """Check ground-truth arrays (names as in the ``.npz`` format) and build the frozen object.

    Raises:
        InvalidInputError: with every problem found, each with its request where it has one.
    """
    if not isinstance(raw, RawArrays):
        raw = RawArrays("<arrays>", dict(raw))
    src, a = raw.source, raw.arrays
    found = ProblemList(raw.problems)
    good = _dtypes(a, src, found)
    for name in ("scene_id", "track_id", "trajectory", "is_ood"):
        if name not in a and name not in raw.unusable:
            found.array("missing_array", f"{name} is missing from ground truth {src}")

    n = next((a[x].shape[0] for x in ("track_id", "scene_id", "trajectory") if x in good and a[x].ndim >= 1), None)
    _shapes(a, good, n, src, found)
    if n == 0:
        found.array("empty", f"ground truth {src} has no requests")
    if {"scene_id", "track_id"} <= good:
        scene, track = a["scene_id"], a["track_id"]
        key = lambda i: (str(scene[i]), int(track[i]))  # noqa: E731
        check_keys(scene, track, key, found)
    else:
        key = lambda i: ("?", int(i))  # noqa: E731
    if "trajectory" in good:
        _positions(a["trajectory"], key, found)
    metadata = _metadata(a["metadata"], src, found) if "metadata" in good else {}
    if found.problems:
        raise InvalidInputError(src, found.problems)
    return GroundTruth(
        scene_id=_frozen(a["scene_id"]),
        track_id=_frozen(a["track_id"].astype(np.int64, copy=False)),
        trajectory=_frozen(a["trajectory"].astype(np.float64, copy=False)),
        is_ood=_frozen(a["is_ood"]),
        tags={name[len(TAG_PREFIX) :]: _frozen(a[name]) for name in sorted(a) if name.startswith(TAG_PREFIX)},
        metadata=metadata,
        source=src,
    )


_DTYPE_KINDS = {"scene_id": "U", "track_id": "iu", "trajectory": "f", "is_ood": "b", "metadata": "U"}
_DTYPE_TEXT = {
    "scene_id": "a unicode string dtype",
    "track_id": "an integer dtype (int64)",
    "trajectory": "dtype float32 or float64",
    "is_ood": "dtype bool",
    "metadata": "a 0-d unicode array holding JSON",
}


def _dtypes(a: Mapping[str, Any], src: str, found: ProblemList) -> set[str]:
    """The names of the known arrays whose dtype is right; a problem for every other array."""
    good = set()
    for name, value in a.items():
        if name.startswith(TAG_PREFIX) and len(name) > len(TAG_PREFIX):
            kind_ok = isinstance(value, np.ndarray) and value.dtype.kind in "Ub"
            what = "a unicode dtype (scene tags) or bool (trajectory tags)"
        elif name in _ARRAYS:
            kind_ok = isinstance(value, np.ndarray) and value.dtype.kind in _DTYPE_KINDS[name]
            if name == "trajectory" and kind_ok and value.dtype not in (np.float32, np.float64):
                kind_ok = False
            what = _DTYPE_TEXT[name]
        else:
            found.add(GROUND_TRUTH_LAYOUT.unknown(name, src))
            continue
        if kind_ok:
            good.add(name)
        else:
            got = getattr(value, "dtype", type(value).__name__)
            found.array("dtype", f"{name} must have {what}; got {got} in {src}")
    return good


def _shapes(a: Mapping[str, Any], good: set[str], n: int | None, src: str, found: ProblemList) -> None:
    """Checks every shape against N (the trajectory's against (N, 25, 2)); drops wrong ones from ``good``."""
    if "trajectory" in good:
        shape = a["trajectory"].shape
        if len(shape) != 3 or shape[0] != n or shape[2] != 2:
            found.array("shape", f"trajectory must have shape (N, 25, 2) with N = {n}; got {shape} in {src}")
            good.discard("trajectory")
        elif shape[1] != HORIZON_STEPS:
            message = f"trajectory must have shape (N, 25, 2); got {shape} in {src} (T = {shape[1]} steps)"
            found.array("horizon", message)
            good.discard("trajectory")
    for name in sorted(good - {"trajectory", "metadata"}):
        if a[name].shape != (n,):
            found.array("shape", f"{name} must have shape (N,) = ({n},); got {a[name].shape} in {src}")
            good.discard(name)


def _positions(trajectory: np.ndarray, key, found: ProblemList) -> None:
    """A problem for every request whose (T, 2) positions are not finite or lie beyond ``MAX_ABS_COORDINATE_M``."""
    bad = (~np.isfinite(trajectory)).sum(axis=(1, 2), dtype=np.int64)
    for i in np.flatnonzero(bad):
        found.add(Problem("nonfinite", f"trajectory must be finite; got {int(bad[i])} NaN/inf value(s)", key(i)))
    with np.errstate(invalid="ignore"):
        far = np.abs(trajectory).max(axis=(1, 2), initial=0.0) > MAX_ABS_COORDINATE_M
    for i in np.flatnonzero(far & (bad == 0)):
        largest = float(np.abs(trajectory[i]).max())
        message = f"trajectory must be within {MAX_ABS_COORDINATE_M:g} m of the agent; got {largest:g}"
        found.add(Problem("range", message, key(i)))


def _metadata(value: np.ndarray, src: str, found: ProblemList) -> dict[str, Any]:
    """The JSON object of a 0-d unicode ``metadata`` array; ``{}`` and a problem when it is not one."""
    try:
        metadata = json.loads(str(value[()])) if value.ndim == 0 else None
    except (json.JSONDecodeError, RecursionError):
        metadata = None
    if not isinstance(metadata, dict):
        found.array("metadata", f"metadata must be a 0-d unicode array holding a JSON object in {src}")
        metadata = {}
    return metadata


def ground_truth_arrays(gt: GroundTruth) -> dict[str, np.ndarray]:
    """The ``.npz`` arrays of a GroundTruth (tags as ``tag_<name>``, metadata as JSON)."""
    arrays = {
        "scene_id": np.asarray(gt.scene_id, dtype=str),
        "track_id": np.asarray(gt.track_id, dtype=np.int64),
        "trajectory": np.asarray(gt.trajectory, dtype=np.float64),
        "is_ood": np.asarray(gt.is_ood, dtype=bool),
    }
    for name, values in gt.tags.items():
        values = np.asarray(values)
        arrays[f"{TAG_PREFIX}{name}"] = values if values.dtype.kind == "b" else values.astype(str)
    if gt.metadata:
        arrays["metadata"] = np.array(json.dumps(dict(gt.metadata), sort_keys=True))
    return arrays


def ground_truth_fingerprint(gt: GroundTruth) -> str:
    """Hex sha256 of the ground truth's arrays (names, dtypes, shapes, bytes) in name order; the free-form
    metadata is left out. Equal for the same requests, futures, subsets and tags, whatever file held them."""
    digest = hashlib.sha256()
    arrays = ground_truth_arrays(gt)
    for name in sorted(set(arrays) - {"metadata"}):
        a = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        digest.update(a.tobytes())
    return digest.hexdigest()
