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
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmark.errors import InvalidInputError, Problem
from benchmark.formats.keys import ProblemList, check_keys, match_keys
from benchmark.formats.limits import MAX_METADATA_CHARS
from benchmark.formats.npy import NUMERIC, TEXT, ArraySpec, Layout
from benchmark.formats.raw import RawArrays, file_format, read_npz, read_pb
from benchmark.formats.types import HORIZON_STEPS, MAX_MODES, GroundTruth, Submission

REQUIRED = ("scene_id", "track_id", "trajectories", "weights", "uncertainty")
OPTIONAL = ("is_ood", "mode_mask", "metadata")
NORMALIZATIONS = ("sum", "softmax")
_FLOAT32 = ("trajectories", "weights", "uncertainty")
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
    good = {name for name in a if name in REQUIRED + OPTIONAL and _dtype_ok(name, a[name], src, found)}
    metadata = _metadata(a.get("metadata"), src, found) if "metadata" in good else {}

    sized = ("track_id", "scene_id", "uncertainty", "trajectories", "weights")
    n = next((int(np.shape(a[x])[0]) for x in sized if x in good and np.ndim(a[x]) >= 1), None)
    k = _shapes(a, good, n, src, found)
    keys_ok = {"scene_id", "track_id"} <= good
    key = _key_function(a, keys_ok)
    if n == 0:
        found.array("empty", f"{src} has no requests")

    if keys_ok:
        check_keys(a["scene_id"], a["track_id"], key, found)
        if ground_truth is not None:
            match_keys(a["scene_id"], a["track_id"], ground_truth, key, found)
    for name in ("trajectories", "uncertainty"):
        if name in good:
            _finite(name, a[name], key, found)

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
        weights = _weights(a["weights"], mask, normalize, key, found)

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


def _dtype_ok(name: str, value: Any, src: str, found: ProblemList) -> bool:
    if name == "metadata" and isinstance(value, Mapping):
        return True
    if not isinstance(value, np.ndarray):
        found.array("dtype", f"{name} must be a NumPy array; got {type(value).__name__} in {src}")
        return False
    kind = value.dtype.kind
    expected = {
        "scene_id": ("U", "a unicode string dtype (e.g. <U16)"),
        "track_id": ("iu", "an integer dtype (int64)"),
        "is_ood": ("b", "dtype bool"),
        "mode_mask": ("b", "dtype bool"),
        "metadata": ("U", "a 0-d unicode array holding JSON"),
    }
    if name in _FLOAT32:
        if value.dtype == np.float32:
            return True
        found.array(
            "dtype",
            f"{name} must have dtype float32; got {value.dtype} in {src} (convert with .astype(np.float32); "
            "values are never rounded silently)",
        )
        return False
    kinds, text = expected[name]
    if kind in kinds:
        return True
    found.array("dtype", f"{name} must have {text}; got {value.dtype} in {src}")
    return False


def _metadata(value: Any, src: str, found: ProblemList) -> Mapping[str, Any]:
    if isinstance(value, Mapping):
        return dict(value)
    if value.ndim != 0:
        found.array("shape", f"metadata must be a 0-d unicode array holding JSON; got shape {value.shape} in {src}")
        return {}
    try:
        parsed = json.loads(str(value[()]))
    except json.JSONDecodeError as error:
        found.array("metadata", f"metadata must hold a JSON object; got invalid JSON ({error}) in {src}")
        return {}
    except RecursionError:
        found.array("metadata", f"metadata must hold a JSON object; got JSON nested too deeply to read in {src}")
        return {}
    if not isinstance(parsed, dict):
        found.array("metadata", f"metadata must hold a JSON object; got {type(parsed).__name__} in {src}")
        return {}
    return parsed


def _shapes(a: dict[str, Any], good: set[str], n: int | None, src: str, found: ProblemList) -> int | None:
    """Check every shape against N and K; drops arrays of wrong shape from ``good``; returns K.

    K is the trajectories' mode count, or (when they are unusable) that of weights or mode_mask, so
    that the weights are still checked when only the trajectories are wrong.
    """
    k = None
    if "trajectories" in good:
        shape = a["trajectories"].shape
        if len(shape) != 4 or shape[3] != 2 or (n is not None and shape[0] != n):
            found.array("shape", f"trajectories must have shape (N, K, 25, 2) with N = {n}; got {shape} in {src}")
        elif shape[2] != HORIZON_STEPS:
            found.array(
                "horizon",
                f"trajectories must have shape (N, K, 25, 2); got {shape} in {src} "
                f"(T = {shape[2]} steps; the Shifts horizon is 25 steps of 0.2 s)",
            )
        elif shape[1] == 0 and "mode_mask" not in a:
            found.array("shape", f"trajectories must have at least one mode; got shape {shape} in {src}")
        else:
            k = shape[1]
        if k is None:
            good.discard("trajectories")
    for name in ("weights", "mode_mask"):
        if k is None and name in good and a[name].ndim == 2 and a[name].shape[0] == n:
            k = a[name].shape[1]
        if name in good and a[name].shape != (n, k):
            found.array("shape", f"{name} must have shape (N, K) = {(n, k)}; got {a[name].shape} in {src}")
            good.discard(name)
    for name in ("scene_id", "track_id", "uncertainty", "is_ood"):
        if name in good and a[name].shape != (n,):
            found.array("shape", f"{name} must have shape (N,) = ({n},); got {a[name].shape} in {src}")
            good.discard(name)
    return k


def _key_function(a: dict[str, Any], keys_ok: bool):
    if keys_ok and a["scene_id"].ndim == 1 and a["track_id"].shape == a["scene_id"].shape:
        scene, track = a["scene_id"], a["track_id"]
        return lambda i: (str(scene[i]), int(track[i]))
    return lambda i: ("?", int(i))  # keys unusable: name the row instead


def _finite(name: str, values: np.ndarray, key, found: ProblemList) -> None:
    bad = ~np.isfinite(values)
    counts = bad.sum(axis=tuple(range(1, values.ndim)), dtype=np.int64)  # (N,); empty arrays give zeros
    for i in np.flatnonzero(counts):
        found.add(Problem("nonfinite", f"{name} must be finite; got {int(counts[i])} NaN/inf value(s)", key(i)))


def _weights(w: np.ndarray, mask: np.ndarray | None, normalize: str | None, key, found: ProblemList) -> np.ndarray:
    """Check (and, when asked, normalise) the weights; returns the weights a Submission stores."""
    finite = np.isfinite(w).all(axis=1)
    _finite("weights", w, key, found)
    real = mask if mask is not None else np.ones(w.shape, dtype=bool)
    if mask is not None:
        for i in np.flatnonzero(((w != 0) & ~mask).any(axis=1) & finite):
            found.add(Problem("padded_weight", "weights of padded modes (mode_mask False) must be 0", key(i)))
    if normalize != "softmax":
        negative = (w < 0) & real
        for i in np.flatnonzero(negative.any(axis=1)):
            modes = np.flatnonzero(negative[i])
            message = f"weights must be >= 0; got {float(w[i, modes[0]])!r} at mode {int(modes[0])}"
            found.add(Problem("negative_weight", message, key(i)))
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):  # non-finite rows are reported above
        w64 = _normalized(w, real, finite, normalize, key, found)
    if normalize is None:
        total = w64.sum(axis=1)
        for i in np.flatnonzero(~np.isclose(total, 1.0) & finite):
            message = f"weights must sum to 1 (|sum - 1| <= 1e-8 + 1e-5); got {float(total[i])!r}"
            found.add(Problem("weight_sum", message, key(i)))
        return w
    return w64.astype(np.float32)


def _normalized(w, real, finite, normalize, key, found: ProblemList) -> np.ndarray:
    """(N, K) float64 weights of the real modes (0 elsewhere), after the opt-in rule when one is given."""
    w64 = np.where(real, w.astype(np.float64), 0.0)
    if normalize == "sum":
        total = w64.sum(axis=1)
        for i in np.flatnonzero((total == 0) & finite):
            found.add(Problem("weight_sum", "weights sum to 0; normalize_weights='sum' cannot rescale them", key(i)))
        w64 = w64 / np.where(total == 0, 1.0, total)[:, None]
    elif normalize == "softmax":
        logits = np.where(real, w.astype(np.float64), -np.inf)
        logits -= np.where(finite, logits.max(axis=1, initial=-np.inf), 0.0)[:, None]
        w64 = np.where(real, np.exp(logits), 0.0)
        w64 /= np.where(w64.sum(axis=1) > 0, w64.sum(axis=1), 1.0)[:, None]
    return w64
