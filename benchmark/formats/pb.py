"""The Shifts ``Submission`` protobuf (``.pb``) as arrays, read and written without per-point objects.

Schema (``proto/shifts.proto``, package ``neurips_dataset``)::

    Submission       { repeated ObjectPrediction predictions = 1; }
    ObjectPrediction { uint64 track_id = 1; string scene_id = 2;
                       repeated WeightedTrajectory weighted_trajectories = 3;
                       float uncertainty_measure = 4; bool is_ood = 5; }
    WeightedTrajectory { Trajectory trajectory = 1; float weight = 2; }
    Trajectory       { repeated Vector3 points = 1; }
    Vector3          { double x = 1; double y = 2; double z = 3; }

Reading follows protobuf semantics: fields in any order, unknown fields skipped, a repeated scalar's
last occurrence wins, a message field given twice is merged (its points concatenated), omitted
fields read as 0 (so an omitted ``uncertainty_measure`` is 0.0). ``z`` is ignored: the Shifts
submission format predicts x and y only. Writing produces the bytes the generated classes'
``SerializeToString()`` would (fields in number order, zero values omitted; ``-0.0`` is written),
which the tests check.

Requests with different numbers of modes come back padded to the largest count with a ``mode_mask``;
padded modes are zeros. A trajectory that does not have exactly ``T`` points is not an error of the
file but of its content: it is returned in ``DecodedPredictions.point_counts`` for the checker.
"""

from __future__ import annotations

import mmap
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.formats.types import HORIZON_STEPS
from benchmark.formats.wire import (
    I32,
    I64,
    LEN,
    VARINT,
    WireError,
    read_fixed,
    read_varints,
    scan_fields,
    top_level_spans,
    varint_sizes,
    write_fixed,
    write_varints,
)
from benchmark.io import atomic_path

_CANONICAL_POINT = 20  # bytes of a points entry with x and y set: key, length 18, 0x09 + 8, 0x11 + 8
_MODES_PER_CHUNK = 100_000  # weighted trajectories decoded per pass (about 2.5 M points)
_REQUESTS_PER_CHUNK = 20_000  # requests encoded per pass


@dataclass(frozen=True, eq=False)
class DecodedPredictions:
    """The content of a ``Submission`` message, unvalidated.

    Attributes:
        scene_id: (N,) unicode.
        track_id: (N,) uint64.
        trajectories: (N, K, T, 2) of the requested dtype; modes with too many points keep the first T.
        weights: (N, K) float32.
        uncertainty: (N,) float32.
        is_ood: (N,) bool.
        mode_mask: (N, K) bool, True for modes present in the file; K is the largest count (may be 0).
        point_counts: (N, K) int64 number of points each mode had in the file (0 for padding).
    """

    scene_id: np.ndarray
    track_id: np.ndarray
    trajectories: np.ndarray
    weights: np.ndarray
    uncertainty: np.ndarray
    is_ood: np.ndarray
    mode_mask: np.ndarray
    point_counts: np.ndarray


def read_predictions(path: str | os.PathLike[str], coord_dtype: type = np.float32) -> DecodedPredictions:
    """Read a ``Submission`` message from a file.

    Args:
        path: the ``.pb`` file.
        coord_dtype: dtype of the returned trajectories (float32 for submissions, float64 for
            ground truth); the file stores doubles.

    Raises:
        WireError: the bytes are truncated or are not a ``Submission`` message.
        OSError: the file cannot be read.
    """
    with open(path, "rb") as handle:
        if os.fstat(handle.fileno()).st_size == 0:
            return decode_predictions(b"", coord_dtype)
        with mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as data:
            return decode_predictions(data, coord_dtype)


def decode_predictions(data: bytes | mmap.mmap, coord_dtype: type = np.float32) -> DecodedPredictions:
    """Decode serialized ``Submission`` bytes; see :func:`read_predictions`."""
    starts, ends = top_level_spans(data, 1)
    buf = np.frombuffer(data, dtype=np.uint8) if len(data) else np.zeros(0, dtype=np.uint8)
    n = starts.shape[0]
    fields = scan_fields(buf, starts, ends)

    track_id = np.zeros(n, dtype=np.uint64)
    hit = fields.last(1, VARINT, "track_id")
    track_id[fields.owner[hit]] = fields.value[hit]
    hit = fields.last(2, LEN, "scene_id")
    scene_id = _decode_strings(data, n, fields.owner[hit], fields.start[hit], fields.end[hit])
    uncertainty = np.zeros(n, dtype=np.float32)
    hit = fields.last(4, I32, "uncertainty_measure")
    uncertainty[fields.owner[hit]] = read_fixed(buf, fields.start[hit], "<f4")
    is_ood = np.zeros(n, dtype=bool)
    hit = fields.last(5, VARINT, "is_ood")
    is_ood[fields.owner[hit]] = fields.value[hit] != 0

    modes = fields.select(3, LEN, "weighted_trajectories")
    mode_request = fields.owner[modes]
    counts = np.bincount(mode_request, minlength=n)
    first = np.cumsum(counts) - counts
    mode_index = np.arange(modes.size) - first[mode_request]
    k = int(counts.max(initial=0))
    mode_mask = np.zeros((n, k), dtype=bool)
    mode_mask[mode_request, mode_index] = True
    trajectories = np.zeros((n, k, HORIZON_STEPS, 2), dtype=coord_dtype)
    weights = np.zeros((n, k), dtype=np.float32)
    point_counts = np.zeros((n, k), dtype=np.int64)
    for a in range(0, modes.size, _MODES_PER_CHUNK):
        part = slice(a, a + _MODES_PER_CHUNK)
        req, idx = mode_request[part], mode_index[part]
        w_fields = scan_fields(buf, fields.start[modes[part]], fields.end[modes[part]])
        hit = w_fields.last(2, I32, "weight")
        weights[req[w_fields.owner[hit]], idx[w_fields.owner[hit]]] = read_fixed(buf, w_fields.start[hit], "<f4")
        hit = w_fields.select(1, LEN, "trajectory")
        xy, count = _points(buf, req.size, w_fields.owner[hit], w_fields.start[hit], w_fields.end[hit])
        point_counts[req, idx] = count
        trajectories[req, idx] = xy
    return DecodedPredictions(scene_id, track_id, trajectories, weights, uncertainty, is_ood, mode_mask, point_counts)


def _points(
    buf: np.ndarray, n_owners: int, owner: np.ndarray, start: np.ndarray, end: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Points of ``Trajectory`` payloads, gathered per weighted trajectory.

    Args:
        n_owners: number of weighted trajectories W.
        owner: (R,) the weighted trajectory each payload belongs to (non-decreasing; a message
            field given twice is merged, so one owner's payloads are concatenated).
        start, end: (R,) payload spans.

    Returns:
        ``(xy, count)``: (W, T, 2) float64 x and y of the first T points of each owner (zeros where
        missing) and (W,) int64 number of points each owner has.
    """
    xy = np.zeros((n_owners, HORIZON_STEPS, 2), dtype=np.float64)
    count = np.zeros(n_owners, dtype=np.int64)
    # Fast path: one payload of T points each with x and y set (the usual encoding): copy whole
    # 500-byte blocks and read the doubles at fixed offsets.
    single = np.ones(owner.size, dtype=bool)
    single[1:] &= owner[1:] != owner[:-1]
    single[:-1] &= owner[1:] != owner[:-1]
    width = HORIZON_STEPS * _CANONICAL_POINT
    fast = np.flatnonzero(single & (end - start == width))
    if fast.size:
        block = _windows(buf, width)[start[fast]].reshape(-1, HORIZON_STEPS, _CANONICAL_POINT)
        ok = ((block[:, :, 0] == 0x0A) & (block[:, :, 1] == 18) & (block[:, :, 2] == 0x09) & (block[:, :, 11] == 0x11)).all(axis=1)
        fast, block = fast[ok], block[ok]
        xy[owner[fast], :, 0] = np.ascontiguousarray(block[:, :, 3:11]).view("<f8")[..., 0]
        xy[owner[fast], :, 1] = np.ascontiguousarray(block[:, :, 12:20]).view("<f8")[..., 0]
        count[owner[fast]] = HORIZON_STEPS
    slow = np.ones(owner.size, dtype=bool)
    slow[fast] = False
    slow = np.flatnonzero(slow)
    if slow.size == 0:
        return xy, count
    p_fields = scan_fields(buf, start[slow], end[slow])
    hit = p_fields.select(1, LEN, "points")
    v_fields = scan_fields(buf, p_fields.start[hit], p_fields.end[hit])
    values = np.zeros((hit.size, 2), dtype=np.float64)
    for axis, name in ((0, "x"), (1, "y")):
        got = v_fields.last(axis + 1, I64, name)
        values[v_fields.owner[got], axis] = read_fixed(buf, v_fields.start[got], "<f8")
    v_fields.select(3, I64, "z")  # checked for its wire type, then ignored
    point_owner = owner[slow][p_fields.owner[hit]]  # non-decreasing, in file order within an owner
    counts = np.bincount(point_owner, minlength=n_owners)
    point = np.arange(point_owner.size) - (np.cumsum(counts) - counts)[point_owner]
    keep = point < HORIZON_STEPS
    xy[point_owner[keep], point[keep]] = values[keep]
    count[counts > 0] = counts[counts > 0]
    return xy, count


def _windows(buf: np.ndarray, width: int) -> np.ndarray:
    """(B - width + 1, width) view whose row i is ``buf[i:i + width]``, writeable when ``buf`` is."""
    rows = max(buf.shape[0] - width + 1, 0)
    return np.lib.stride_tricks.as_strided(buf, shape=(rows, width), strides=(1, 1), writeable=buf.flags.writeable)


def _decode_strings(data: bytes | mmap.mmap, n: int, owner: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(N,) unicode array of UTF-8 string fields; messages without the field get ``""``."""
    values = [""] * n
    try:
        for i, s, e in zip(owner.tolist(), start.tolist(), end.tolist()):
            values[i] = data[s:e].decode("utf-8")
    except UnicodeDecodeError as error:
        raise WireError(f"scene_id at byte {error.start + s} is not UTF-8") from None
    return np.asarray(values, dtype=str)


def write_predictions(
    path: str | os.PathLike[str],
    *,
    scene_id: np.ndarray,
    track_id: np.ndarray,
    trajectories: np.ndarray,
    weights: np.ndarray,
    uncertainty: np.ndarray,
    is_ood: np.ndarray,
    mode_mask: np.ndarray,
) -> None:
    """Write a ``Submission`` message atomically, streaming it in chunks of requests.

    Args:
        scene_id: (N,) str. track_id: (N,) non-negative integers.
        trajectories: (N, K, T, 2) float, written as doubles (float32 values exactly).
        weights: (N, K) and uncertainty: (N,), written as float32.
        is_ood: (N,) bool. mode_mask: (N, K) bool; only modes marked True are written.
    """
    with atomic_path(Path(path)) as tmp, open(tmp, "wb") as out:
        for chunk in encode_predictions(scene_id, track_id, trajectories, weights, uncertainty, is_ood, mode_mask):
            out.write(chunk)


def encode_predictions(
    scene_id: Sequence[str] | np.ndarray,
    track_id: np.ndarray,
    trajectories: np.ndarray,
    weights: np.ndarray,
    uncertainty: np.ndarray,
    is_ood: np.ndarray,
    mode_mask: np.ndarray,
) -> Iterator[memoryview]:
    """Serialized ``Submission`` bytes in pieces whose concatenation is the whole message."""
    n = len(track_id)
    for a in range(0, n, _REQUESTS_PER_CHUNK):
        part = slice(a, a + _REQUESTS_PER_CHUNK)
        yield _encode_chunk(
            [str(s).encode("utf-8") for s in scene_id[part]],
            np.asarray(track_id[part]).astype(np.uint64),
            np.asarray(trajectories[part], dtype=np.float64),
            np.asarray(weights[part], dtype=np.float32),
            np.asarray(uncertainty[part], dtype=np.float32),
            np.asarray(is_ood[part], dtype=bool),
            np.asarray(mode_mask[part], dtype=bool),
        )


def _encode_chunk(
    scenes: list[bytes],
    track: np.ndarray,
    traj: np.ndarray,
    weights: np.ndarray,
    u: np.ndarray,
    ood: np.ndarray,
    mask: np.ndarray,
) -> memoryview:
    """Encode n ObjectPrediction entries; sizes are computed bottom-up, then bytes scattered."""
    n = track.shape[0]
    req, mode = np.nonzero(mask)  # (M,), request-major as the modes are written
    pts = np.ascontiguousarray(traj[req, mode])  # (M, T, 2) float64
    bits = pts.view(np.uint64)
    has_x, has_y = bits[..., 0] != 0, bits[..., 1] != 0  # (M, T); -0.0 has bits and is written
    plen = 9 * (has_x.astype(np.int64) + has_y)
    psize = 2 + plen
    tlen = psize.sum(axis=1)
    w = weights[req, mode]
    has_w = w.view(np.uint32) != 0
    wlen = 1 + varint_sizes(tlen) + tlen + 5 * has_w
    wsize = 1 + varint_sizes(wlen) + wlen
    slen = np.fromiter((len(s) for s in scenes), dtype=np.int64, count=n)
    ssize = np.where(slen > 0, 1 + varint_sizes(slen) + slen, 0)
    tsize = np.where(track != 0, 1 + varint_sizes(track), 0)
    has_u = u.view(np.uint32) != 0
    wsum = np.bincount(req, weights=wsize, minlength=n).astype(np.int64)
    olen = tsize + ssize + wsum + 5 * has_u + 2 * ood
    osize = 1 + varint_sizes(olen) + olen
    ostart = np.cumsum(osize) - osize
    out = np.zeros(int(osize.sum()), dtype=np.uint8)

    out[ostart] = 0x0A
    body = ostart + 1 + write_varints(out, ostart + 1, olen)
    on = track != 0
    out[body[on]] = 0x08
    write_varints(out, body[on] + 1, track[on])
    on = slen > 0
    at = body[on] + tsize[on]
    out[at] = 0x12
    at = at + 1 + write_varints(out, at + 1, slen[on])
    text = np.frombuffer(b"".join(scenes), dtype=np.uint8)
    out[np.repeat(at - (np.cumsum(slen[on]) - slen[on]), slen[on]) + np.arange(text.size)] = text

    within = np.cumsum(wsize) - wsize
    first = np.searchsorted(req, np.arange(n))
    wstart = (body + tsize + ssize)[req] + within - within[first[req]]
    out[wstart] = 0x1A
    wbody = wstart + 1 + write_varints(out, wstart + 1, wlen)
    out[wbody] = 0x0A
    tbody = wbody + 1 + write_varints(out, wbody + 1, tlen)
    full = (has_x & has_y).all(axis=1)  # modes whose points are all 20-byte entries
    if full.any():
        block = np.empty((int(full.sum()), HORIZON_STEPS, _CANONICAL_POINT), dtype=np.uint8)
        block[:, :, :3] = (0x0A, 18, 0x09)
        block[:, :, 11] = 0x11
        coords = pts[full].view(np.uint8).reshape(-1, HORIZON_STEPS, 2, 8)
        block[:, :, 3:11] = coords[:, :, 0]
        block[:, :, 12:20] = coords[:, :, 1]
        _windows(out, HORIZON_STEPS * _CANONICAL_POINT)[tbody[full]] = block.reshape(block.shape[0], -1)
    rest = ~full
    pstart = tbody[rest][:, None] + np.cumsum(psize[rest], axis=1) - psize[rest]  # (M', T)
    has_x, has_y = has_x[rest], has_y[rest]
    out[pstart] = 0x0A
    out[pstart + 1] = plen[rest]
    at = pstart[has_x] + 2
    out[at] = 0x09
    write_fixed(out, at + 1, pts[rest][..., 0][has_x], "<f8")
    at = (pstart + 2 + 9 * has_x)[has_y]
    out[at] = 0x11
    write_fixed(out, at + 1, pts[rest][..., 1][has_y], "<f8")
    at = (tbody + tlen)[has_w]
    out[at] = 0x15
    write_fixed(out, at + 1, w[has_w], "<f4")
    at = (body + olen - 5 * has_u - 2 * ood)[has_u]
    out[at] = 0x25
    write_fixed(out, at + 1, u[has_u], "<f4")
    at = (body + olen - 2)[ood]
    out[at] = 0x28
    out[at + 1] = 1
    return memoryview(out)
