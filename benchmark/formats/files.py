"""Loading, saving and converting submission and ground-truth files (``.npz`` and ``.pb``).

The npz submission format (``np.savez``; read with ``allow_pickle=False``, so an object array is
rejected, never unpickled):

=================  ===============  =======================================================
array              shape, dtype     meaning
=================  ===============  =======================================================
``scene_id``       (N,) unicode     scene of each request
``track_id``       (N,) int64       track of each request (>= 0); (scene_id, track_id) is the key
``trajectories``   (N, K, 25, 2)    predicted positions, float32 metres in the agent frame,
                   float32          steps 0.2 s .. 5.0 s
``weights``        (N, K) float32   mode weights, >= 0, summing to 1 per request
``uncertainty``    (N,) float32     finite; higher means less certain
``is_ood``         (N,) bool        optional: the submission's own shifted/in-distribution guess
``mode_mask``      (N, K) bool      optional extension: True for real modes when requests have
                                    different mode counts; padded modes have weight 0
``metadata``       0-d unicode      optional JSON object: team, method, description, ...
=================  ===============  =======================================================

The ``.pb`` format is the Shifts ``Submission`` message (see :mod:`benchmark.formats.pb`); it has no
place for ``metadata``, so converting to it drops that (the conversion report says so).

Files are read at a cost bounded by :mod:`benchmark.formats.limits` (headers checked before data,
caps on sizes and counts); a file over a cap is refused with a message naming the cap.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import numpy as np

from benchmark.errors import BenchmarkError
from benchmark.formats import pb
from benchmark.formats.ground_truth import (
    GROUND_TRUTH_LAYOUT,
    _from_pb,
    ground_truth_arrays,
    ground_truth_from_arrays,
    read_ground_truth,
)
from benchmark.formats.raw import RawArrays, file_format, npz_names, read_npz, read_pb
from benchmark.formats.types import GroundTruth, Submission
from benchmark.formats.validate import SUBMISSION_LAYOUT, validate_submission
from benchmark.io import atomic_path

KINDS = ("auto", "submission", "ground_truth")


def load_submission(
    path: str | os.PathLike[str],
    *,
    normalize_weights: str | None = None,
    ground_truth: GroundTruth | None = None,
) -> Submission:
    """Read and check a submission file.

    Args:
        path: an ``.npz`` (format above) or ``.pb`` (Shifts ``Submission``) file.
        normalize_weights: None to use the weights as submitted (the default and the official rule),
            ``"sum"`` or ``"softmax"`` to opt in to normalising them; recorded on the result.
        ground_truth: when given, its keys are checked in the same pass (missing and unknown keys).

    Returns:
        The frozen, validated Submission.

    Raises:
        UnreadableFileError: the file cannot be read at all (one line naming it), or declares more than
            :mod:`benchmark.formats.limits` accepts.
        InvalidInputError: every problem of the content, each with its request; for an ``.npz``, a
            member whose header declares an impossible dtype or shape (or, with ``ground_truth``, more
            than twice its N requests) is reported without its data being read.
    """
    return validate_submission(path, ground_truth, normalize_weights=normalize_weights).raise_if_invalid()


def submission_arrays(sub: Submission) -> dict[str, np.ndarray]:
    """The ``.npz`` arrays of a Submission (``mode_mask`` only when some modes are padded)."""
    arrays = {
        "scene_id": np.asarray(sub.scene_id, dtype=str),
        "track_id": np.asarray(sub.track_id, dtype=np.int64),
        "trajectories": np.asarray(sub.trajectories, dtype=np.float32),
        "weights": np.asarray(sub.weights, dtype=np.float32),
        "uncertainty": np.asarray(sub.uncertainty, dtype=np.float32),
    }
    if sub.is_ood is not None:
        arrays["is_ood"] = np.asarray(sub.is_ood, dtype=bool)
    if not np.all(sub.mode_mask):
        arrays["mode_mask"] = np.asarray(sub.mode_mask, dtype=bool)
    if sub.metadata:
        arrays["metadata"] = np.array(_json(sub.metadata))
    return arrays


def _json(metadata) -> str:
    try:
        return json.dumps(dict(metadata), sort_keys=True)
    except (TypeError, ValueError) as error:
        raise BenchmarkError(f"metadata must be JSON-serialisable; {error}") from None


def save_submission(sub: Submission, path: str | os.PathLike[str]) -> None:
    """Check ``sub`` and write it atomically as ``.npz`` or ``.pb`` (chosen by the file name).

    Raises:
        InvalidInputError: ``sub`` is not a valid submission (nothing is written).
    """
    fmt = file_format(path)
    sub = validate_submission(sub).raise_if_invalid()
    if fmt == ".npz":
        arrays = submission_arrays(sub)
        with atomic_path(path) as tmp:
            np.savez(tmp, **arrays)
        return
    is_ood = sub.is_ood if sub.is_ood is not None else np.zeros(sub.n, dtype=bool)
    pb.write_predictions(
        path,
        scene_id=sub.scene_id,
        track_id=sub.track_id,
        trajectories=sub.trajectories,
        weights=sub.weights,
        uncertainty=sub.uncertainty,
        is_ood=is_ood,
        mode_mask=sub.mode_mask,
    )


def load_ground_truth(path: str | os.PathLike[str]) -> GroundTruth:
    """Read and check a ground-truth file (``.npz`` or ``.pb``; see :mod:`benchmark.formats.ground_truth`).

    Raises:
        UnreadableFileError: the file cannot be read at all.
        InvalidInputError: every problem of its content.
    """
    return read_ground_truth(path)


def save_ground_truth(gt: GroundTruth, path: str | os.PathLike[str]) -> None:
    """Check ``gt`` and write it atomically as ``.npz`` or ``.pb``; ``.pb`` drops tags and metadata.

    Raises:
        InvalidInputError: ``gt`` is not valid ground truth (nothing is written).
    """
    fmt = file_format(path)
    arrays = ground_truth_arrays(gt)
    gt = ground_truth_from_arrays(RawArrays(gt.source, arrays))
    if fmt == ".npz":
        with atomic_path(path) as tmp:
            np.savez(tmp, **arrays)
        return
    pb.write_predictions(
        path,
        scene_id=gt.scene_id,
        track_id=gt.track_id,
        trajectories=gt.trajectory[:, None],
        weights=np.ones((gt.n, 1), dtype=np.float32),
        uncertainty=np.zeros(gt.n, dtype=np.float32),
        is_ood=gt.is_ood,
        mode_mask=np.ones((gt.n, 1), dtype=bool),
    )


@dataclass(frozen=True)
class ConversionReport:
    """What :func:`convert` did.

    Attributes:
        kind: ``"submission"`` or ``"ground_truth"``.
        n: number of requests written.
        dropped: what the target format has no place for and was left out (e.g. ``"metadata"``).
    """

    kind: str
    n: int
    dropped: tuple[str, ...] = ()


def convert(src: str | os.PathLike[str], dst: str | os.PathLike[str], *, kind: str = "auto") -> ConversionReport:
    """Convert a submission or ground-truth file between ``.npz`` and ``.pb``; the input is checked.

    Args:
        src: the file to read. dst: the file to write (atomically; its suffix picks the format).
        kind: ``"submission"``, ``"ground_truth"`` or ``"auto"``: an ``.npz`` is told by its arrays
            (``trajectories`` or ``trajectory``); a ``.pb`` is ground truth when every request has one
            trajectory of weight 1 and uncertainty 0, else a submission. The report names the kind used.

    Raises:
        UnreadableFileError, InvalidInputError: the input cannot be read or is invalid (nothing written).
    """
    if kind not in KINDS:
        raise BenchmarkError(f"kind must be one of {', '.join(KINDS)}; got {kind!r}")
    dst_fmt = file_format(dst)
    if file_format(src) == ".npz":
        if kind == "auto":
            kind = _kind_of_arrays(npz_names(src, "file"), os.fspath(src))
        raw = read_npz(src, "file", GROUND_TRUTH_LAYOUT if kind == "ground_truth" else SUBMISSION_LAYOUT)
    else:
        raw = read_pb(src, "file", coord_dtype=np.float64)
        if kind == "auto":
            kind = _kind_of_pb(raw.decoded)
    if kind == "ground_truth":
        gt = ground_truth_from_arrays(_from_pb(raw) if raw.decoded is not None else raw)
        save_ground_truth(gt, dst)
        dropped = [name for name, present in (("tags", gt.tags), ("metadata", gt.metadata)) if present]
        return ConversionReport(kind, gt.n, tuple(dropped) if dst_fmt == ".pb" else ())
    if raw.decoded is not None:
        arrays = dict(raw.arrays, trajectories=raw.arrays["trajectories"].astype(np.float32))
        raw = RawArrays(raw.source, arrays, raw.problems, raw.unusable, raw.decoded)
    sub = validate_submission(raw).raise_if_invalid()
    save_submission(sub, dst)
    dropped = ["metadata"] if dst_fmt == ".pb" and sub.metadata else []
    return ConversionReport(kind, sub.n, tuple(dropped))


def _kind_of_pb(d: pb.DecodedPredictions) -> str:
    one = d.mode_mask.shape[1] == 1 and bool(np.all(d.mode_counts == 1))
    if one and np.all(d.weights == 1) and np.all(d.uncertainty == 0):
        return "ground_truth"
    return "submission"


def _kind_of_arrays(names: list[str], source: str) -> str:
    if "trajectories" in names:
        return "submission"
    if "trajectory" in names:
        return "ground_truth"
    raise BenchmarkError(
        f"cannot tell whether {source} is a submission (array 'trajectories') or ground truth "
        "(array 'trajectory'); pass the kind explicitly"
    )
