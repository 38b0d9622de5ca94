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

A reader can bound what a hostile file costs (:class:`DecodeLimits`, set by
:mod:`benchmark.formats.raw` from :mod:`benchmark.formats.limits`): the number of requests and the
fields of any one message (both checked while scanning, before the arrays are allocated), the modes
kept per request (the arrays are padded to at most that many; the true counts are returned) and the
length of a scene id.
"""

from __future__ import annotations

import contextlib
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
    LimitError,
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
_POINT = np.dtype(  # that entry as a packed record (the doubles are unaligned)
    {
        "names": ["key", "size", "x_key", "x", "y_key", "y"],
        "formats": ["u1", "u1", "u1", "<f8", "u1", "<f8"],
        "offsets": [0, 1, 2, 3, 11, 12],
        "itemsize": _CANONICAL_POINT,
    }
)
_MODES_PER_CHUNK = 100_000  # weighted trajectories decoded per pass (about 2.5 M points)
# bytes of messages scanned per pass: a pass holds about 75 bytes per field found, and a field can
# take 2 bytes, so about 300 MB at most; canonical requests of 5 modes are about 2.6 kB each
_BYTES_PER_PASS = 4 * 2**20
_EMPTY = np.zeros(0, dtype=np.int64)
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
        mode_mask: (N, K) bool, True for modes kept; K is the largest count (may be 0), or the reader's
            ``max_modes`` when a request has more.
        point_counts: (N, K) int64 number of points each mode had in the file (0 for padding).
        mode_counts: (N,) int64 number of modes each request has in the file (may exceed K).
    """

    scene_id: np.ndarray
    track_id: np.ndarray
    trajectories: np.ndarray
    weights: np.ndarray
    uncertainty: np.ndarray
    is_ood: np.ndarray
    mode_mask: np.ndarray
    point_counts: np.ndarray
    mode_counts: np.ndarray


@dataclass(frozen=True)
class DecodeLimits:
    """What a reader accepts from a file; None: no limit.

    Attributes:
        max_requests: the most top-level fields (requests) of the ``Submission``.
        max_modes: the most modes kept per request; further modes are counted, not decoded.
        max_id_bytes: the longest scene id, in UTF-8 bytes.
        max_message_fields: the most fields of one nested message (a request, a mode, a point); the
            decoding cost grows with it, not only with the file's size.
    """

    max_requests: int | None = None
    max_modes: int | None = None
    max_id_bytes: int | None = None
    max_message_fields: int | None = None


NO_LIMITS = DecodeLimits()


def read_predictions(
    path: str | os.PathLike[str], coord_dtype: type = np.float32, limits: DecodeLimits = NO_LIMITS
) -> DecodedPredictions:
    """Read a ``Submission`` message from a file.

    Args:
        path: the ``.pb`` file.
        coord_dtype: dtype of the returned trajectories (float32 for submissions, float64 for
            ground truth); the file stores doubles.
        limits: what the file may declare.

    Raises:
        WireError: the bytes are truncated or are not a ``Submission`` message.
        LimitError: the file declares more than ``limits`` accept.
        OSError: the file cannot be read.
    """
    with open(path, "rb") as handle:
        if os.fstat(handle.fileno()).st_size == 0:
            return decode_predictions(b"", coord_dtype, limits)
        data = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
    try:
        return decode_predictions(data, coord_dtype, limits)
    finally:
        # the frames of a failed decode still view the map, and closing it then would raise BufferError
        # over the real error; the map is unmapped when they are gone
        with contextlib.suppress(BufferError):
            data.close()


def decode_predictions(
    data: bytes | mmap.mmap, coord_dtype: type = np.float32, limits: DecodeLimits = NO_LIMITS
) -> DecodedPredictions:
    """Decode serialized ``Submission`` bytes; see :func:`read_predictions`.

    Messages are scanned in passes of about ``_BYTES_PER_PASS`` bytes, so that what a pass holds
    (some 75 bytes per field, and a field can be 2 bytes) stays bounded whatever the file holds.
    """
    starts, ends = top_level_spans(data, 1, limits.max_requests)
    buf = np.frombuffer(data, dtype=np.uint8) if len(data) else np.zeros(0, dtype=np.uint8)
    n = starts.shape[0]
    track_id = np.zeros(n, dtype=np.uint64)
    uncertainty = np.zeros(n, dtype=np.float32)
    is_ood = np.zeros(n, dtype=bool)
    counts = np.zeros(n, dtype=np.int64)
    scenes: list[tuple[np.ndarray, ...]] = []
    kept_modes: list[tuple[np.ndarray, ...]] = []
    for part in _passes(starts, ends):
        fields = scan_fields(buf, starts[part], ends[part], limits.max_message_fields)
        owner = fields.owner + part.start
        hit = fields.last(1, VARINT, "track_id")
        track_id[owner[hit]] = fields.value[hit]
        hit = fields.last(2, LEN, "scene_id")
        scenes.append((owner[hit], fields.start[hit], fields.end[hit]))
        hit = fields.last(4, I32, "uncertainty_measure")
        uncertainty[owner[hit]] = read_fixed(buf, fields.start[hit], "<f4")
        hit = fields.last(5, VARINT, "is_ood")
        is_ood[owner[hit]] = fields.value[hit] != 0
        modes = fields.select(3, LEN, "weighted_trajectories")
        request = owner[modes]
        local = np.bincount(fields.owner[modes], minlength=part.stop - part.start)
        counts[part] = local
        index = np.arange(modes.size) - (np.cumsum(local) - local)[fields.owner[modes]]
        if limits.max_modes is not None:  # modes beyond are counted, not kept: padding to them could be huge
            keep = index < limits.max_modes
            modes, request, index = modes[keep], request[keep], index[keep]
        kept_modes.append((request, index, fields.start[modes], fields.end[modes]))

    scene_owner, scene_start, scene_end = (np.concatenate(c) for c in zip(*scenes)) if scenes else (_EMPTY,) * 3
    lengths = scene_end - scene_start
    if limits.max_id_bytes is not None and np.any(lengths > limits.max_id_bytes):
        i = int(np.argmax(lengths > limits.max_id_bytes))
        raise LimitError(
            f"a scene_id of {int(lengths[i])} bytes (request {int(scene_owner[i])}), more than {limits.max_id_bytes}",
            "max_id_bytes",
        )
    scene_id = _decode_strings(data, n, scene_owner, scene_start, scene_end)

    mode_request, mode_index, mode_start, mode_end = (
        (np.concatenate(c) for c in zip(*kept_modes)) if kept_modes else (_EMPTY,) * 4
    )
    k = int(counts.max(initial=0))
    if limits.max_modes is not None:
        k = min(k, limits.max_modes)
    mode_mask = np.zeros((n, k), dtype=bool)
    mode_mask[mode_request, mode_index] = True
    trajectories = np.zeros((n, k, HORIZON_STEPS, 2), dtype=coord_dtype)
    weights = np.zeros((n, k), dtype=np.float32)
    point_counts = np.zeros((n, k), dtype=np.int64)
    for part in _passes(mode_start, mode_end, _MODES_PER_CHUNK):
        req, idx = mode_request[part], mode_index[part]
        w_fields = scan_fields(buf, mode_start[part], mode_end[part], limits.max_message_fields)
        hit = w_fields.last(2, I32, "weight")
        weights[req[w_fields.owner[hit]], idx[w_fields.owner[hit]]] = read_fixed(buf, w_fields.start[hit], "<f4")
        hit = w_fields.select(1, LEN, "trajectory")
        xy, count = _points(
            buf, req.size, w_fields.owner[hit], w_fields.start[hit], w_fields.end[hit], limits.max_message_fields
        )
        point_counts[req, idx] = count
        with np.errstate(over="ignore"):  # a double beyond float32 becomes inf, which the checker reports
            trajectories[req, idx] = xy
    return DecodedPredictions(
        scene_id, track_id, trajectories, weights, uncertainty, is_ood, mode_mask, point_counts, counts
    )


def _passes(starts: np.ndarray, ends: np.ndarray, max_count: int | None = None) -> Iterator[slice]:
    """Consecutive runs of messages of at most ``_BYTES_PER_PASS`` bytes together (and ``max_count``
    messages); a longer message is a run of its own."""
    total = np.cumsum(ends - starts)
    a = 0
    while a < total.size:
        before = int(total[a - 1]) if a else 0
        b = max(int(np.searchsorted(total, before + _BYTES_PER_PASS, side="right")), a + 1)
        if max_count is not None:
            b = min(b, a + max_count)
        yield slice(a, b)
        a = b


def _points(
    buf: np.ndarray, n_owners: int, owner: np.ndarray, start: np.ndarray, end: np.ndarray, max_fields: int | None
) -> tuple[np.ndarray, np.ndarray]:
    """Points of ``Trajectory`` payloads, gathered per weighted trajectory.

    Args:
        n_owners: number of weighted trajectories W.
        owner: (R,) the weighted trajectory each payload belongs to (non-decreasing; a message
            field given twice is merged, so one owner's payloads are concatenated).
        start, end: (R,) payload spans.
        max_fields: the most fields of one ``Trajectory`` or ``Vector3`` message (None: no limit).

    Returns:
        ``(xy, count)``: (W, T, 2) float64 x and y of the first T points of each owner (zeros where
        missing) and (W,) int64 number of points each owner has.
    """
    xy = np.zeros((n_owners, HORIZON_STEPS, 2), dtype=np.float64)
    count = np.zeros(n_owners, dtype=np.int64)
    # Fast path: one payload of T points each with x and y set (the usual encoding): copy whole
    # 500-byte blocks and read them as packed records.
    single = np.ones(owner.size, dtype=bool)
    single[1:] &= owner[1:] != owner[:-1]
    single[:-1] &= owner[1:] != owner[:-1]
    width = HORIZON_STEPS * _CANONICAL_POINT
    fast = np.flatnonzero(single & (end - start == width))
    if fast.size:
        points = _windows(buf, width)[start[fast]].view(_POINT).reshape(fast.size, HORIZON_STEPS)  # (R', T)
        ok = (points["key"] == 0x0A) & (points["size"] == 18) & (points["x_key"] == 0x09) & (points["y_key"] == 0x11)
        ok = ok.all(axis=1)
        if not ok.all():
            fast, points = fast[ok], points[ok]
        xy[owner[fast], :, 0] = points["x"]
        xy[owner[fast], :, 1] = points["y"]
        count[owner[fast]] = HORIZON_STEPS
    slow = np.ones(owner.size, dtype=bool)
    slow[fast] = False
    slow = np.flatnonzero(slow)
    if slow.size == 0:
        return xy, count
    p_fields = scan_fields(buf, start[slow], end[slow], max_fields)
    hit = p_fields.select(1, LEN, "points")
    point_owner = owner[slow][p_fields.owner[hit]]  # non-decreasing, in file order within an owner
    counts = np.bincount(point_owner, minlength=n_owners)
    point = np.arange(point_owner.size) - (np.cumsum(counts) - counts)[point_owner]
    keep = point < HORIZON_STEPS  # points beyond T are counted, not decoded
    hit, point_owner, point = hit[keep], point_owner[keep], point[keep]
    v_fields = scan_fields(buf, p_fields.start[hit], p_fields.end[hit], max_fields)
    values = np.zeros((hit.size, 2), dtype=np.float64)
    for axis, name in ((0, "x"), (1, "y")):
        got = v_fields.last(axis + 1, I64, name)
        values[v_fields.owner[got], axis] = read_fixed(buf, v_fields.start[got], "<f8")
    v_fields.select(3, I64, "z")  # checked for its wire type, then ignored
    xy[point_owner, point] = values
    count[counts > 0] = counts[counts > 0]
    return xy, count


def _windows(buf: np.ndarray, width: int) -> np.ndarray:
    """(B - width + 1, width) view whose row i is ``buf[i:i + width]``, writeable when ``buf`` is."""
    rows = max(buf.shape[0] - width + 1, 0)
    return np.lib.stride_tricks.as_strided(buf, shape=(rows, width), strides=(1, 1), writeable=buf.flags.writeable)


def _decode_strings(
    data: bytes | mmap.mmap, n: int, owner: np.ndarray, start: np.ndarray, end: np.ndarray
) -> np.ndarray:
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
