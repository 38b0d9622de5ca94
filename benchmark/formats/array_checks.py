"""The checks of a submission's arrays, one concern each, for :mod:`benchmark.formats.validate`.

Each check adds what it finds to a :class:`~benchmark.formats.keys.ProblemList`, one problem per request
where a request is at fault (named by its key), and never stops at the first; the rules and their
sources are in ``docs/metrics.md`` ("What a submission must satisfy").
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from benchmark.errors import Problem
from benchmark.formats.keys import ProblemList
from benchmark.formats.types import HORIZON_STEPS

FLOAT32_ARRAYS = ("trajectories", "weights", "uncertainty")


def dtype_ok(name: str, value: Any, src: str, found: ProblemList) -> bool:
    """Whether array ``name`` has its dtype (float32 exactly for the coordinates, weights and U); a
    problem naming the expected and the found dtype otherwise."""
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
    if name in FLOAT32_ARRAYS:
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


def parse_metadata(value: Any, src: str, found: ProblemList) -> Mapping[str, Any]:
    """The ``metadata`` JSON object (a 0-d unicode array, or a mapping given in memory); ``{}`` and a
    problem when it is not one."""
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


def check_shapes(a: dict[str, Any], good: set[str], n: int | None, src: str, found: ProblemList) -> int | None:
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


def key_function(a: dict[str, Any], keys_ok: bool):
    """Row -> the request key ``(scene_id, track_id)`` that problems name, or ``("?", row)`` when the
    keys themselves are unusable."""
    if keys_ok and a["scene_id"].ndim == 1 and a["track_id"].shape == a["scene_id"].shape:
        scene, track = a["scene_id"], a["track_id"]
        return lambda i: (str(scene[i]), int(track[i]))
    return lambda i: ("?", int(i))  # keys unusable: name the row instead


def check_finite(name: str, values: np.ndarray, key, found: ProblemList) -> None:
    """A problem for every request with a NaN or inf in ``values`` (N, ...), with their count."""
    bad = ~np.isfinite(values)
    counts = bad.sum(axis=tuple(range(1, values.ndim)), dtype=np.int64)  # (N,); empty arrays give zeros
    for i in np.flatnonzero(counts):
        found.add(Problem("nonfinite", f"{name} must be finite; got {int(counts[i])} NaN/inf value(s)", key(i)))


def check_weights(w: np.ndarray, mask: np.ndarray | None, normalize: str | None, key, found: ProblemList) -> np.ndarray:
    """Check (and, when asked, normalise) the weights; returns the weights a Submission stores."""
    finite = np.isfinite(w).all(axis=1)
    check_finite("weights", w, key, found)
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
