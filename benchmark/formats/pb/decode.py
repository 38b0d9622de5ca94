"""Reading the Shifts ``Submission`` protobuf into arrays (the format and its semantics: :mod:`benchmark.formats.pb`).

The wire format is decoded one nesting level at a time over all messages at once
(:mod:`benchmark.formats.wire`): the requests, then their weighted trajectories, then their points, whose
usual 20-byte encoding is read as packed records (:mod:`benchmark.formats.pb.layout`).
"""

from __future__ import annotations

import contextlib
import mmap
import os
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from benchmark.formats.pb.layout import CANONICAL_POINT, POINT, windows
from benchmark.formats.types import HORIZON_STEPS
from benchmark.formats.wire import (
    I32,
    I64,
    LEN,
    VARINT,
    LimitError,
    WireError,
    read_fixed,
    scan_fields,
    top_level_spans,
)

_MODES_PER_CHUNK = 100_000  # weighted trajectories decoded per pass (about 2.5 M points)
# bytes of messages scanned per pass: a pass holds about 75 bytes per field found, and a field can
# take 2 bytes, so about 300 MB at most; canonical requests of 5 modes are about 2.6 kB each
_BYTES_PER_PASS = 4 * 2**20
_EMPTY = np.zeros(0, dtype=np.int64)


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
    found = _scan_requests(buf, starts, ends, limits)
    scene_id = _scene_ids(data, n, found.scenes, limits.max_id_bytes)
    k = int(found.mode_counts.max(initial=0))
    if limits.max_modes is not None:
        k = min(k, limits.max_modes)
    trajectories, weights, mode_mask, point_counts = _decode_modes(buf, n, k, found.modes, coord_dtype, limits)
    return DecodedPredictions(
        scene_id, found.track_id, trajectories, weights, found.uncertainty, found.is_ood, mode_mask, point_counts,
        found.mode_counts,
    )


@dataclass(frozen=True, eq=False)
class _Requests:
    """The scalar fields of N ``ObjectPrediction`` messages, and the spans of their strings and modes.

    Attributes:
        track_id, uncertainty, is_ood: (N,) the scalar fields (0 where omitted).
        mode_counts: (N,) int64 weighted trajectories of each request in the file.
        scenes: (owner, start, end) of each ``scene_id`` field kept (the last of a request).
        modes: (request, index, start, end) of each weighted trajectory kept (at most ``max_modes``
            per request), in file order.
    """

    track_id: np.ndarray
    uncertainty: np.ndarray
    is_ood: np.ndarray
    mode_counts: np.ndarray
    scenes: tuple[np.ndarray, np.ndarray, np.ndarray]
    modes: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _scan_requests(buf: np.ndarray, starts: np.ndarray, ends: np.ndarray, limits: DecodeLimits) -> _Requests:
    """Scans the requests spanning ``starts[i]:ends[i]`` of ``buf``, a pass of messages at a time."""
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
    scene_spans = tuple(np.concatenate(c) for c in zip(*scenes)) if scenes else (_EMPTY,) * 3
    mode_spans = tuple(np.concatenate(c) for c in zip(*kept_modes)) if kept_modes else (_EMPTY,) * 4
    return _Requests(track_id, uncertainty, is_ood, counts, scene_spans, mode_spans)


def _scene_ids(data: bytes | mmap.mmap, n: int, spans: tuple[np.ndarray, ...], max_bytes: int | None) -> np.ndarray:
    """(N,) the scene ids of the ``scene_id`` fields at ``spans``, refusing one longer than ``max_bytes``."""
    owner, start, end = spans
    lengths = end - start
    if max_bytes is not None and np.any(lengths > max_bytes):
        i = int(np.argmax(lengths > max_bytes))
        raise LimitError(
            f"a scene_id of {int(lengths[i])} bytes (request {int(owner[i])}), more than {max_bytes}", "max_id_bytes"
        )
    return _decode_strings(data, n, owner, start, end)


def _decode_modes(
    buf: np.ndarray, n: int, k: int, spans: tuple[np.ndarray, ...], coord_dtype: type, limits: DecodeLimits
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The weighted trajectories at ``spans`` (:attr:`_Requests.modes`) into (N, K) arrays.

    Returns:
        ``(trajectories, weights, mode_mask, point_counts)`` as in :class:`DecodedPredictions`.
    """
    mode_request, mode_index, mode_start, mode_end = spans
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
    return trajectories, weights, mode_mask, point_counts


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
    width = HORIZON_STEPS * CANONICAL_POINT
    fast = np.flatnonzero(single & (end - start == width))
    if fast.size:
        points = windows(buf, width)[start[fast]].view(POINT).reshape(fast.size, HORIZON_STEPS)  # (R', T)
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
