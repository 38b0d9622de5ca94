"""The submission checker: arrays in, a frozen :class:`~benchmark.formats.types.Submission` out.

Every problem is found in one pass and reported with the request ``(scene_id, track_id)`` it concerns;
nothing is fixed silently. The rules, with their sources, are in ``docs/metrics.md`` ("What a submission must satisfy"):

- arrays ``scene_id`` (N,) unicode, ``track_id`` (N,) integer >= 0, ``trajectories`` (N, K, 25, 2)
  float32, ``weights`` (N, K) float32, ``uncertainty`` (N,) float32, optional ``is_ood`` (N,) bool,
  ``mode_mask`` (N, K) bool and ``metadata`` (0-d unicode JSON object); no other arrays;
- 1 <= modes <= 25 per request (the official scorer would silently keep the 25 largest weights);
- every value finite; weights >= 0, 0 on padded modes, summing to 1 within numpy ``isclose``'s
  default tolerance, ``|sum - 1| <= 1e-8 + 1e-5`` (sums taken in float64);
- keys non-empty, unique and, given ground truth, exactly its keys.

A file is read within the limits of :mod:`benchmark.formats.limits`: the header of every ``.npz``
member is checked against :data:`SUBMISSION_LAYOUT` before its data is read (a member declaring an
impossible dtype or shape, K > 25, or more requests than twice the ground truth's is reported and not
read), and a ``.pb`` over its caps is refused before it is parsed.

All-equal uncertainty is a warning, not an error: every R-AUC then equals its random baseline, which is
what an omitted ``uncertainty_measure`` in a ``.pb`` (read as 0.0) produces.

Weights given as logits or unnormalised scores are accepted only with an explicit
``normalize_weights``: ``"sum"`` divides by the sum over real modes, ``"softmax"`` takes the softmax over
real modes (negative values allowed); the rule is recorded on the Submission.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmark.errors import InvalidInputError, Problem
from benchmark.formats.array_checks import (
    check_finite,
    check_shapes,
    check_weights,
    dtype_ok,
    key_function,
    parse_metadata,
)
from benchmark.formats.keys import ProblemList, check_keys, match_keys
from benchmark.formats.limits import MAX_METADATA_CHARS
from benchmark.formats.npy import NUMERIC, TEXT, ArraySpec, Layout
from benchmark.formats.raw import RawArrays, file_format, read_npz, read_pb
from benchmark.formats.types import HORIZON_STEPS, MAX_MODES, GroundTruth, Submission

REQUIRED = ("scene_id", "track_id", "trajectories", "weights", "uncertainty")
OPTIONAL = ("is_ood", "mode_mask", "metadata")
NORMALIZATIONS = ("sum", "softmax")
_MODE_ARRAYS = frozenset({"trajectories", "weights", "mode_mask"})

# what the headers of a submission .npz may declare; dtypes and shapes are then checked exactly below
SUBMISSION_LAYOUT = Layout(
    "a submission",
    {
        "scene_id": ArraySpec(("N",), TEXT, "a unicode string dtype (e.g. <U16)"),
        "track_id": ArraySpec(("N",), NUMERIC, "an integer dtype (int64)"),
        "trajectories": ArraySpec(("N", "K", HORIZON_STEPS, 2), NUMERIC, "dtype float32"),
        "weights": ArraySpec(("N", "K"), NUMERIC, "dtype float32"),
        "uncertainty": ArraySpec(("N",), NUMERIC, "dtype float32"),
        "is_ood": ArraySpec(("N",), NUMERIC, "dtype bool"),
        "mode_mask": ArraySpec(("N", "K"), NUMERIC, "dtype bool"),
        "metadata": ArraySpec((), TEXT, "a 0-d unicode array holding JSON", MAX_METADATA_CHARS),
    },
)


@dataclass(frozen=True, eq=False)
class ValidationReport:
    """What the checker found.

    Attributes:
        source: the file (or ``"<arrays>"``) checked.
        n: number of requests found (0 when it could not be told).
        num_modes: padded mode count K (0 when it could not be told).
        errors: every problem that makes the input invalid.
        warnings: problems that do not (all-equal uncertainty).
        submission: the validated object when there are no errors, else None.
    """

    source: str
    n: int
    num_modes: int
    errors: tuple[Problem, ...]
    warnings: tuple[Problem, ...]
    submission: Submission | None

    @property
    def ok(self) -> bool:
        """True when there are no errors."""
        return not self.errors

    def counts(self) -> dict[str, int]:
        """Number of errors per kind, in first-seen order."""
        return self.error().counts()

    def error(self) -> InvalidInputError:
        """The errors as one exception (with a count per kind)."""
        return InvalidInputError(self.source, list(self.errors))

    def raise_if_invalid(self) -> Submission:
        """The validated Submission, or raise :class:`InvalidInputError` with every error."""
        if self.submission is None:
            raise self.error()
        return self.submission

    def summary(self) -> str:
        """``"ok: N requests, K modes"`` or the first line of the error report."""
        if self.ok:
            return f"ok: {self.n} requests, {self.num_modes} modes"
        return str(self.error()).splitlines()[0]


def validate_submission(
    sub_or_raw: Submission | RawArrays | Mapping[str, Any] | str | os.PathLike[str],
    ground_truth: GroundTruth | None = None,
    *,
    normalize_weights: str | None = None,
) -> ValidationReport:
    """Check a submission and, when valid, build the frozen :class:`Submission`.

    Args:
        sub_or_raw: a file path (``.npz`` or ``.pb``), arrays read from one (:class:`RawArrays`), a
            mapping of array name to array, or a Submission (checked again, e.g. one built in memory).
        ground_truth: when given, the submission's keys must be exactly its keys.
        normalize_weights: None (weights used as submitted), ``"sum"`` or ``"softmax"``.

    Returns:
        A report with every error and warning; ``report.submission`` is set when there are no errors.

    Raises:
        UnreadableFileError: the file cannot be read at all (one line naming it), or declares more than
            the limits of :mod:`benchmark.formats.limits` accept (with ``ground_truth``, N is capped
            relative to its N).
        BenchmarkError: unknown file type or normalisation.
    """
    raw = as_raw(sub_or_raw, None if ground_truth is None else ground_truth.n)
    if normalize_weights not in (None, *NORMALIZATIONS):
        raise InvalidInputError(
            raw.source,
            [Problem("option", f"normalize_weights must be 'sum', 'softmax' or None; got {normalize_weights!r}")],
        )
    report = _check(raw, ground_truth, normalize_weights)
    if isinstance(sub_or_raw, Submission) and report.submission is not None and normalize_weights is None:
        # checked again as given: its weights are still the product of the rule it was loaded with
        kept = dataclasses.replace(report.submission, weight_normalization=sub_or_raw.weight_normalization)
        report = dataclasses.replace(report, submission=kept)
    return report


def as_raw(
    sub_or_raw: Submission | RawArrays | Mapping[str, Any] | str | os.PathLike[str], reference_n: int | None = None
) -> RawArrays:
    """The arrays of any accepted submission input, unvalidated.

    Args:
        sub_or_raw: see :func:`validate_submission`.
        reference_n: N of the ground truth a file will be checked against; it caps what is read.
    """
    if isinstance(sub_or_raw, RawArrays):
        return _from_pb(sub_or_raw) if sub_or_raw.decoded is not None else sub_or_raw
    if isinstance(sub_or_raw, Submission):
        arrays = {
            name: getattr(sub_or_raw, name)
            for name in (*REQUIRED, "mode_mask", "is_ood", "metadata")
            if getattr(sub_or_raw, name) is not None
        }
        return RawArrays(sub_or_raw.source, arrays)
    if isinstance(sub_or_raw, Mapping):
        return RawArrays("<arrays>", dict(sub_or_raw))
    if file_format(sub_or_raw) == ".npz":
        return read_npz(sub_or_raw, "submission", SUBMISSION_LAYOUT, reference_n=reference_n)
    return _from_pb(read_pb(sub_or_raw, "submission", reference_n=reference_n))


def _from_pb(raw: RawArrays) -> RawArrays:
    """A decoded ``.pb``'s arrays, with a problem per request of more than MAX_MODES modes.

    Only MAX_MODES modes of a request are decoded, so when one has more, the mode arrays are not
    checked further (their problems would be those of the modes left out).
    """
    counts = raw.decoded.mode_counts
    over = np.flatnonzero(counts > MAX_MODES)
    if over.size == 0:
        return raw
    d = raw.decoded
    found = tuple(
        Problem("too_many_modes", _too_many(int(counts[i]), "request has"), (str(d.scene_id[i]), int(d.track_id[i])))
        for i in over
    )
    arrays = {name: value for name, value in raw.arrays.items() if name not in _MODE_ARRAYS}
    return RawArrays(raw.source, arrays, raw.problems + found, raw.unusable | _MODE_ARRAYS, d)


def _check(raw: RawArrays, ground_truth: GroundTruth | None, normalize: str | None) -> ValidationReport:
    src, a = raw.source, raw.arrays
    found = ProblemList(raw.problems)
    for name in a:
        if name not in REQUIRED + OPTIONAL:
            found.add(SUBMISSION_LAYOUT.unknown(name, src))
    for name in REQUIRED:
        if name not in a and name not in raw.unusable:
            found.array("missing_array", f"{name} is missing from {src}")
    good = {name for name in a if name in REQUIRED + OPTIONAL and dtype_ok(name, a[name], src, found)}
    metadata = parse_metadata(a.get("metadata"), src, found) if "metadata" in good else {}

    sized = ("track_id", "scene_id", "uncertainty", "trajectories", "weights")
    n = next((int(np.shape(a[x])[0]) for x in sized if x in good and np.ndim(a[x]) >= 1), None)
    k = check_shapes(a, good, n, src, found)
    keys_ok = {"scene_id", "track_id"} <= good
    key = key_function(a, keys_ok)
    if n == 0:
        found.array("empty", f"{src} has no requests")

    if keys_ok:
        check_keys(a["scene_id"], a["track_id"], key, found)
        if ground_truth is not None:
            match_keys(a["scene_id"], a["track_id"], ground_truth, key, found)
    for name in ("trajectories", "uncertainty"):
        if name in good:
            check_finite(name, a[name], key, found)

    mask = a["mode_mask"] if "mode_mask" in good else None
    if k is not None:
        per_request = mask.sum(axis=1) if mask is not None else np.full(n, k)
        for i in np.flatnonzero(per_request == 0):
            found.add(Problem("no_modes", "request has no modes (every mode_mask entry is False)", key(i)))
        if mask is not None:
            for i in np.flatnonzero(per_request > MAX_MODES):
                found.add(Problem("too_many_modes", _too_many(int(per_request[i]), "request has"), key(i)))
        if k > MAX_MODES and (mask is None or not np.any(per_request > MAX_MODES)):
            found.array("too_many_modes", _too_many(k, f"submission {src} has K ="))

    weights = None
    if "weights" in good and k is not None:
        weights = check_weights(a["weights"], mask, normalize, key, found)

    warning = None
    if "uncertainty" in good and n == len(a["uncertainty"]):
        warning = constant_uncertainty(a["uncertainty"], src)
    return _report(raw, found, n, k, (warning,) if warning else (), weights, mask, metadata, normalize)


def constant_uncertainty(uncertainty: np.ndarray, source: str) -> Problem | None:
    """The warning for a (N,) uncertainty that is the same for every request (N >= 2), else None."""
    if uncertainty.shape[0] < 2 or not np.all(uncertainty == uncertainty[0]):
        return None
    return Problem(
        "constant_uncertainty",
        f"uncertainty is {float(uncertainty[0])!r} for all {uncertainty.shape[0]} requests in {source}: every R-AUC "
        "will equal its random baseline (an omitted uncertainty_measure in a .pb reads as 0.0)",
    )


def _report(raw, found, n, k, warnings, weights, mask, metadata, normalize) -> ValidationReport:
    submission = None
    if not found.problems:
        a = raw.arrays
        trajectories = a["trajectories"]
        if mask is None:
            mask = np.ones(trajectories.shape[:2], dtype=bool)
        elif not mask.all() and np.any(trajectories[~mask] != 0):
            trajectories = trajectories.copy()
            trajectories[~mask] = 0  # padded modes are ignored; stored as zeros as the type promises
        submission = Submission(
            scene_id=_frozen(a["scene_id"]),
            track_id=_frozen(a["track_id"].astype(np.int64, copy=False)),
            trajectories=_frozen(trajectories),
            weights=_frozen(weights),
            uncertainty=_frozen(a["uncertainty"]),
            mode_mask=_frozen(mask),
            is_ood=_frozen(a["is_ood"]) if "is_ood" in a else None,
            metadata=metadata,
            source=raw.source,
            weight_normalization=normalize,
        )
    return ValidationReport(raw.source, n or 0, k or 0, tuple(found.problems), tuple(warnings), submission)


def _frozen(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.flags.writeable = False
    return view


def _too_many(count: int, what: str) -> str:
    return (
        f"{what} {count} modes; at most {MAX_MODES} are allowed (the official Shifts scorer would silently keep "
        f"the {MAX_MODES} largest weights without renormalising, which changes avgADE and breaks the weight sum)"
    )
