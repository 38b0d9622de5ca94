"""Random corruptions of valid files: the loaders end in success or in their own one-line-per-problem error.

Every example starts from a valid submission and ground truth (N = 6 requests, K = 3 modes), corrupts
one of them (dtypes, shapes, lengths 0 and 1, NaN/inf, missing/extra/renamed arrays, duplicated keys,
object arrays, hand-written ``.npy`` headers, truncated or random bytes, ``.pb`` files holding another
message or garbage) and loads both. The property: either the pair loads and scores, or an
:class:`InvalidInputError` (or its :class:`UnreadableFileError`) names the file with one line per
problem; never another exception.
"""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

from benchmark.errors import InvalidInputError
from benchmark.evaluate import evaluate
from benchmark.formats import (
    UnreadableFileError,
    load_ground_truth,
    load_submission,
    save_ground_truth,
    save_submission,
    shifts_pb2,
    validate_submission,
)
from benchmark.formats.ground_truth import ground_truth_from_arrays
from synthetic_submissions import synthetic_arrays
from _wire import length_delimited as _field, varint as _varint

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.control import currently_in_test_context  # noqa: E402

N, K = 6, 3
# derandomized: the same examples on every run (and no example database written into the tree)
FUZZ = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])


def _base() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    sub, gt = synthetic_arrays(N, K, n_scenes=2, seed=7)
    sub["is_ood"] = gt["is_ood"].copy()
    sub["metadata"] = np.array(json.dumps({"team": "fuzz"}))
    gt["tag_track"] = np.array(["Moscow"] * N)
    gt["tag_kMoveLeft"] = np.arange(N) % 2 == 0
    return sub, gt


BASE_SUB, BASE_GT = _base()
BASES = {"submission": BASE_SUB, "ground truth": BASE_GT}


def _pb_bytes(save, value, suffix=".pb") -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"x{suffix}"
        save(value, path)
        return path.read_bytes()


VALID_SUB_PB = _pb_bytes(save_submission, validate_submission(BASE_SUB).raise_if_invalid())
VALID_GT_PB = _pb_bytes(save_ground_truth, ground_truth_from_arrays(BASE_GT))

# --- array-level corruptions: each takes hypothesis' draw and the arrays, and changes them in place

DTYPES = [np.float16, np.float32, np.float64, ">f4", np.int8, np.int64, np.uint64, np.bool_, "<U4", "S4",
          np.complex64, "M8[s]", object]
NAMES = ["scene_id", "track_id", "trajectories", "weights", "uncertainty", "is_ood", "mode_mask", "metadata",
         "trajectory", "tag_track", "tag_", "extra", "Trajectories", "weight", "", "a/b", "x.npy"]
SIZES = [0, 1, 2, N - 1, N, N + 1, 2 * N + 1, K, 25, 26]


def _as(value: np.ndarray, dtype) -> np.ndarray:
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            return np.asarray(value).astype(dtype)
    except (TypeError, ValueError):
        return np.zeros(np.shape(value), dtype=dtype)


def retype(draw, a):
    name = draw(st.sampled_from(sorted(a)))
    a[name] = _as(a[name], draw(st.sampled_from(DTYPES)))


def reshape(draw, a):
    name = draw(st.sampled_from(sorted(a)))
    shape = tuple(draw(st.lists(st.sampled_from(SIZES), max_size=5)))
    a[name] = np.resize(a[name], shape) if a[name].size else np.zeros(shape, a[name].dtype)


def length(draw, a):
    n = draw(st.sampled_from([0, 1, N - 1, N + 1, 2 * N, 2 * N + 1, 3 * N]))
    names = [x for x in a if a[x].ndim >= 1]
    for name in draw(st.sampled_from([names, names[:1], names[-1:]])):
        rows = a[name].shape[0]
        a[name] = np.take(a[name], np.arange(n) % rows, axis=0) if rows else np.zeros((n, *a[name].shape[1:]))


def value(draw, a):
    names = [x for x in a if a[x].dtype.kind in "fc" and a[x].size]
    if names:
        name = draw(st.sampled_from(names))
        index = draw(st.integers(0, a[name].size - 1))
        with np.errstate(over="ignore", invalid="ignore"):
            a[name].flat[index] = draw(st.sampled_from([np.nan, np.inf, -np.inf, 1e38, -1e38, -1.0, 0.0, 2.0, 1e7, 1e300]))


def drop(draw, a):
    if a:
        a.pop(draw(st.sampled_from(sorted(a))))


def extra(draw, a):
    shapes = [(3,), (N,), (N, K), (), (N, K, 25, 2)]
    a[draw(st.sampled_from(NAMES))] = np.zeros(draw(st.sampled_from(shapes)))


def rename(draw, a):
    if a:
        old = draw(st.sampled_from(sorted(a)))
        a[draw(st.sampled_from(NAMES + ["tag_" + old]))] = a.pop(old)


def keys(draw, a):
    if "scene_id" in a and a["scene_id"].dtype.kind == "U" and a["scene_id"].size:
        a["scene_id"] = a["scene_id"].astype("<U300")
        i = draw(st.integers(0, a["scene_id"].size - 1))
        j = draw(st.integers(0, a["scene_id"].size - 1))
        a["scene_id"].flat[i] = draw(st.sampled_from(["", "elsewhere", "\x00", "\ud800", "new\nline", "s" * 300,
                                                      str(a["scene_id"].flat[j])]))
    if "track_id" in a and a["track_id"].dtype.kind in "iu" and a["track_id"].size:
        i = draw(st.integers(0, a["track_id"].size - 1))
        a["track_id"].flat[i] = draw(st.sampled_from([0, 1, 2, 2**40, np.iinfo(a["track_id"].dtype).max]))


def duplicate(draw, a):
    shapes = [np.shape(a[x]) for x in ("scene_id", "track_id") if x in a]
    if len(shapes) == 2 and len(shapes[0]) == 1 and shapes[0] == shapes[1] and shapes[0][0] > 1:
        i, j = draw(st.lists(st.integers(0, shapes[0][0] - 1), min_size=2, max_size=2, unique=True))
        a["scene_id"][j], a["track_id"][j] = a["scene_id"][i], a["track_id"][i]


def weights(draw, a):
    if "weights" in a and a["weights"].ndim == 2 and a["weights"].size:
        row = draw(st.integers(0, a["weights"].shape[0] - 1))
        a["weights"][row] = draw(st.sampled_from([0.0, -0.5, 1.0, 1e-45, 0.5]))


def modes(draw, a):
    k = draw(st.sampled_from([0, 1, 25, 26, 30]))
    for name in ("trajectories", "weights"):
        if name in a and a[name].ndim >= 2:
            a[name] = np.resize(a[name], (a[name].shape[0], k, *a[name].shape[2:]))
    if "weights" in a and a["weights"].ndim == 2 and k:
        a["weights"][:] = np.float32(1 / k)
    if draw(st.booleans()) and "weights" in a and a["weights"].ndim == 2:
        a["mode_mask"] = np.asarray(draw(st.lists(st.booleans(), min_size=a["weights"].size,
                                                  max_size=a["weights"].size)), dtype=bool).reshape(a["weights"].shape)


def metadata(draw, a):
    text = draw(st.one_of(st.text(max_size=20), st.sampled_from(
        ['{"a": 1}', "[1]", "[" * 5000 + "]" * 5000, '{"a": NaN}', "null", '"x"', "{" * 300])))
    a["metadata"] = np.array(text) if draw(st.booleans()) else np.array([text, text])


def odd_dtypes(draw, a):
    name = draw(st.sampled_from(sorted(a) or ["extra"]))
    rows = a[name].shape[0] if name in a and a[name].ndim else N
    a[name] = draw(st.sampled_from([
        np.zeros(rows, dtype=[("a", "<f4"), ("b", "<i4")]),
        np.array(["x" * 300] * rows),
        np.zeros(rows, dtype=object),
        np.array([{"a": 1}] * rows, dtype=object),
        np.zeros((rows, 0)),
    ]))


MUTATIONS = [retype, reshape, length, value, drop, extra, rename, keys, duplicate, weights, modes, metadata,
             odd_dtypes]


@st.composite
def corrupted_arrays(draw, which: str):
    arrays = {name: array.copy() for name, array in BASES[which].items()}
    for mutate in draw(st.lists(st.sampled_from(MUTATIONS), min_size=1, max_size=3)):
        mutate(draw, arrays)
    return arrays


# --- byte-level corruptions of a whole file


@st.composite
def corrupted_bytes(draw, data: bytes):
    how = draw(st.sampled_from(["as is", "truncate", "flip", "append", "random", "empty"]))
    if how == "truncate":
        return data[: draw(st.integers(0, max(len(data) - 1, 0)))]
    if how == "flip":
        out = bytearray(data)
        for _ in range(draw(st.integers(1, 5))):
            if out:
                i = draw(st.integers(0, len(out) - 1))
                out[i] ^= draw(st.integers(1, 255))
        return bytes(out)
    if how == "append":
        return data + draw(st.binary(min_size=1, max_size=64))
    if how == "random":
        return draw(st.binary(max_size=300))
    if how == "empty":
        return b""
    return data


def _npz(arrays, compressed: bool) -> bytes:
    buffer = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buffer, **arrays)
    return buffer.getvalue()


@st.composite
def npz_files(draw, which: str):
    data = _npz(draw(corrupted_arrays(which)), draw(st.booleans()))
    return draw(corrupted_bytes(data)) if draw(st.integers(0, 3)) == 0 else data


# --- hand-written .npy members: a header that may declare anything, then a few bytes of data

DESCRS = ["<f4", "<f8", ">f4", "<f2", "|b1", "<i8", "<u8", "<U8", "|S8", "|O", "<c8", "<U100000", "<M8[s]", "|V8",
          [("a", "<f4")], ("<f4", (3,)), "<f16"]
DIMS = [-1, 0, 1, 2, N, K, 25, 26, 2 * N + 1, 10**6, 10**12, 2**62]


@st.composite
def npy_member(draw) -> bytes:
    kind = draw(st.sampled_from(["header", "header", "header", "version 3", "bad header", "no magic"]))
    if kind == "no magic":
        return draw(st.binary(max_size=40))
    if kind == "bad header":
        body = draw(st.sampled_from([b"not a dict", b"{'descr': '<f4'}", b"{'descr': 1, 'fortran_order': 0, 'shape': 3}",
                                     b"((((((((((((((((((((((((((((((((((((((((((((((((((((((((("]))
        return b"\x93NUMPY\x01\x00" + len(body).to_bytes(2, "little") + body
    header = {"descr": draw(st.sampled_from(DESCRS)), "fortran_order": draw(st.booleans()),
              "shape": tuple(draw(st.lists(st.sampled_from(DIMS), max_size=5)))}
    out = io.BytesIO()
    if kind == "version 3":
        out.write(b"\x93NUMPY\x03\x00" + (16).to_bytes(4, "little") + b"{}".ljust(16))
    elif draw(st.booleans()):
        np.lib.format.write_array_header_1_0(out, header)
    else:
        np.lib.format.write_array_header_2_0(out, header)
    try:
        nbytes = int(np.prod(header["shape"])) * np.dtype(header["descr"]).itemsize
    except (TypeError, ValueError, OverflowError):
        nbytes = 0
    size = nbytes if 0 <= nbytes <= 4096 and draw(st.booleans()) else draw(st.integers(0, 64))
    out.write(draw(st.binary(min_size=size, max_size=size)) if size <= 64 else bytes(size))
    return out.getvalue()


@st.composite
def hand_written_npz(draw, which: str):
    arrays = BASES[which]
    members = {f"{name}.npy": _npy(array) for name, array in arrays.items()}
    for name in draw(st.lists(st.sampled_from(sorted(arrays) + ["extra"]), min_size=1, max_size=3)):
        members[f"{name}.npy"] = draw(npy_member())
    compression = draw(st.sampled_from([zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED]))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=compression) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


# --- .pb files




@st.composite
def pb_files(draw, which: str):
    valid = VALID_SUB_PB if which == "submission" else VALID_GT_PB
    op = shifts_pb2.Submission.FromString(VALID_SUB_PB).predictions[0]
    kind = draw(st.sampled_from(["corrupt", "corrupt", "other message", "random fields", "many modes", "long id",
                                 "many requests"]))
    if kind == "corrupt":
        return draw(corrupted_bytes(valid))
    if kind == "other message":
        message = draw(st.sampled_from([op, op.weighted_trajectories[0], op.weighted_trajectories[0].trajectory,
                                        op.weighted_trajectories[0].trajectory.points[0], shifts_pb2.Submission()]))
        other = VALID_GT_PB if which == "submission" else VALID_SUB_PB
        return draw(st.sampled_from([message.SerializeToString(), other]))
    if kind == "random fields":
        fields = draw(st.lists(st.tuples(st.integers(1, 6), st.sampled_from([0, 1, 2, 5]),
                                         st.binary(max_size=12)), max_size=8))
        body = b"".join(_varint(n << 3 | t) + (_varint(len(p)) + p if t == 2 else p) for n, t, p in fields)
        return _field(1, body) * draw(st.integers(1, 3))
    if kind == "many modes":
        count = draw(st.sampled_from([26, 30, 999, 1100]))
        mode = op.weighted_trajectories[0].SerializeToString() if draw(st.booleans()) else b""
        return _field(1, b"\x08\x01\x12\x01s" + _field(3, mode) * count) + valid
    if kind == "long id":
        return _field(1, b"\x08\x01" + _field(2, b"s" * draw(st.sampled_from([257, 1025, 5000])))) + valid
    return b"\x0a\x00" * draw(st.sampled_from([N + 1, 2 * N + 1, 200]))


# --- the property


def _assert_reported(error: InvalidInputError, path: Path) -> None:
    """The error names ``path`` and has one line per problem (a header line first), or is one line."""
    text = str(error)
    for problem in error.problems:
        _event(problem.kind)
    assert error.problems and str(path) in text, text
    lines = text.splitlines()
    if isinstance(error, UnreadableFileError):
        assert len(lines) == 1, text
        return
    listed = min(len(error.problems), error.max_listed)
    assert lines[0].startswith(f"{path}: {len(error.problems)} problem(s) ("), text
    assert len(lines) == 1 + listed + (len(error.problems) > error.max_listed), text


def _load_and_score(sub_path: Path, gt_path: Path) -> str:
    """``"scored"``, or which file was rejected; any exception other than InvalidInputError escapes."""
    try:
        gt = load_ground_truth(gt_path)
    except InvalidInputError as error:
        _assert_reported(error, gt_path)
        return "ground truth rejected"
    try:
        sub = load_submission(sub_path, ground_truth=gt)
    except InvalidInputError as error:
        _assert_reported(error, sub_path)
        return "submission rejected"
    result = evaluate(sub, gt, n_resamples=0)
    assert result.subsets["full"].n == gt.n
    json.dumps(result.to_json_dict(), allow_nan=False)  # what --json writes: strict JSON
    return "scored"


def _check(sub: tuple[str, bytes], gt: tuple[str, bytes]) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        sub_path, gt_path = Path(tmp) / f"sub{sub[0]}", Path(tmp) / f"gt{gt[0]}"
        sub_path.write_bytes(sub[1])
        gt_path.write_bytes(gt[1])
        outcome = _load_and_score(sub_path, gt_path)
    _event(outcome)
    return outcome


def _event(name: str) -> None:
    """Count ``name`` in hypothesis' statistics (``--hypothesis-show-statistics``)."""
    if currently_in_test_context():
        hypothesis.event(name)


VALID_SUB = (".npz", _npz(BASE_SUB, False))
VALID_GT = (".npz", _npz(BASE_GT, False))


def test_the_valid_pair_scores():
    assert _check(VALID_SUB, VALID_GT) == "scored"
    assert _check((".pb", VALID_SUB_PB), (".pb", VALID_GT_PB)) == "scored"


@FUZZ
@given(data=npz_files("submission"))
def test_corrupted_submission_npz(data):
    _check((".npz", data), VALID_GT)


@FUZZ
@given(data=hand_written_npz("submission"))
def test_submission_npz_with_hand_written_headers(data):
    _check((".npz", data), VALID_GT)


@FUZZ
@given(data=pb_files("submission"))
def test_corrupted_submission_pb(data):
    _check((".pb", data), VALID_GT)


@FUZZ
@given(data=st.one_of(npz_files("ground truth"), hand_written_npz("ground truth")))
def test_corrupted_ground_truth_npz(data):
    _check(VALID_SUB, (".npz", data))


@FUZZ
@given(data=pb_files("ground truth"))
def test_corrupted_ground_truth_pb(data):
    _check(VALID_SUB, (".pb", data))
