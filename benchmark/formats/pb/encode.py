"""Writing arrays as the Shifts ``Submission`` protobuf (the format: :mod:`benchmark.formats.pb`).

A chunk of requests is encoded without per-point objects: the size of every message is computed
bottom-up (points, trajectories, weighted trajectories, requests), which fixes where each field's bytes
go, and then every field of a kind is scattered into the output in one vectorised step. Fields are in
field-number order and zero values are omitted, as ``SerializeToString()`` writes them.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from benchmark.formats.pb.layout import CANONICAL_POINT, windows
from benchmark.formats.types import HORIZON_STEPS
from benchmark.formats.wire import varint_sizes, write_fixed, write_varints
from benchmark.io import atomic_path

_REQUESTS_PER_CHUNK = 20_000  # requests encoded per pass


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


class _Modes(NamedTuple):
    """The M weighted trajectories of a chunk, request-major as they are written, with their sizes."""

    req: np.ndarray  # (M,) request of each
    pts: np.ndarray  # (M, T, 2) float64 points
    has_x: np.ndarray  # (M, T) x is written (non-zero bits: -0.0 is written)
    has_y: np.ndarray  # (M, T) y is written
    plen: np.ndarray  # (M, T) length of each Vector3 message
    psize: np.ndarray  # (M, T) bytes of each points entry (key, length, message)
    tlen: np.ndarray  # (M,) length of each Trajectory message
    weight: np.ndarray  # (M,) float32
    has_w: np.ndarray  # (M,) the weight is written
    wlen: np.ndarray  # (M,) length of each WeightedTrajectory message
    wsize: np.ndarray  # (M,) bytes of each weighted_trajectories entry


class _Requests(NamedTuple):
    """The n ObjectPrediction entries of a chunk: sizes and where each one's body starts."""

    slen: np.ndarray  # (n,) bytes of the scene id
    ssize: np.ndarray  # (n,) bytes of the scene_id field (0 when empty)
    tsize: np.ndarray  # (n,) bytes of the track_id field (0 when 0)
    has_u: np.ndarray  # (n,) the uncertainty is written
    olen: np.ndarray  # (n,) length of each ObjectPrediction message
    body: np.ndarray  # (n,) offset of each message's first field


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
    modes = _mode_sizes(traj, weights, mask)
    out, requests = _request_heads(scenes, track, u, ood, modes)
    _write_modes(out, modes, requests)
    _write_request_tails(out, requests, u, ood)
    return memoryview(out)


def _mode_sizes(traj: np.ndarray, weights: np.ndarray, mask: np.ndarray) -> _Modes:
    """The modes marked in (n, K) ``mask`` and the size of every message inside them."""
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
    return _Modes(req, pts, has_x, has_y, plen, psize, tlen, w, has_w, wlen, wsize)


def _request_heads(
    scenes: list[bytes], track: np.ndarray, u: np.ndarray, ood: np.ndarray, modes: _Modes
) -> tuple[np.ndarray, _Requests]:
    """The output buffer of the chunk, with each request's key, length, track_id and scene_id written."""
    n = track.shape[0]
    slen = np.fromiter((len(s) for s in scenes), dtype=np.int64, count=n)
    ssize = np.where(slen > 0, 1 + varint_sizes(slen) + slen, 0)
    tsize = np.where(track != 0, 1 + varint_sizes(track), 0)
    has_u = u.view(np.uint32) != 0
    wsum = np.bincount(modes.req, weights=modes.wsize, minlength=n).astype(np.int64)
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
    return out, _Requests(slen, ssize, tsize, has_u, olen, body)


def _write_modes(out: np.ndarray, modes: _Modes, requests: _Requests) -> None:
    """Every weighted_trajectories entry: its key and length, the trajectory's points, the weight."""
    req, n = modes.req, requests.body.shape[0]
    within = np.cumsum(modes.wsize) - modes.wsize
    first = np.searchsorted(req, np.arange(n))
    wstart = (requests.body + requests.tsize + requests.ssize)[req] + within - within[first[req]]
    out[wstart] = 0x1A
    wbody = wstart + 1 + write_varints(out, wstart + 1, modes.wlen)
    out[wbody] = 0x0A
    tbody = wbody + 1 + write_varints(out, wbody + 1, modes.tlen)
    _write_points(out, modes, tbody)
    at = (tbody + modes.tlen)[modes.has_w]
    out[at] = 0x15
    write_fixed(out, at + 1, modes.weight[modes.has_w], "<f4")


def _write_points(out: np.ndarray, modes: _Modes, tbody: np.ndarray) -> None:
    """The points of every trajectory, whose bytes start at ``tbody``: modes whose points all have x and
    y set as one copied block each, the others field by field."""
    pts, has_x, has_y = modes.pts, modes.has_x, modes.has_y
    full = (has_x & has_y).all(axis=1)  # modes whose points are all 20-byte entries
    if full.any():
        block = np.empty((int(full.sum()), HORIZON_STEPS, CANONICAL_POINT), dtype=np.uint8)
        block[:, :, :3] = (0x0A, 18, 0x09)
        block[:, :, 11] = 0x11
        coords = pts[full].view(np.uint8).reshape(-1, HORIZON_STEPS, 2, 8)
        block[:, :, 3:11] = coords[:, :, 0]
        block[:, :, 12:20] = coords[:, :, 1]
        windows(out, HORIZON_STEPS * CANONICAL_POINT)[tbody[full]] = block.reshape(block.shape[0], -1)
    rest = ~full
    psize = modes.psize[rest]
    pstart = tbody[rest][:, None] + np.cumsum(psize, axis=1) - psize  # (M', T)
    has_x, has_y = has_x[rest], has_y[rest]
    out[pstart] = 0x0A
    out[pstart + 1] = modes.plen[rest]
    at = pstart[has_x] + 2
    out[at] = 0x09
    write_fixed(out, at + 1, pts[rest][..., 0][has_x], "<f8")
    at = (pstart + 2 + 9 * has_x)[has_y]
    out[at] = 0x11
    write_fixed(out, at + 1, pts[rest][..., 1][has_y], "<f8")


def _write_request_tails(out: np.ndarray, requests: _Requests, u: np.ndarray, ood: np.ndarray) -> None:
    """The last fields of each request: uncertainty_measure and is_ood."""
    body, olen, has_u = requests.body, requests.olen, requests.has_u
    at = (body + olen - 5 * has_u - 2 * ood)[has_u]
    out[at] = 0x25
    write_fixed(out, at + 1, u[has_u], "<f4")
    at = (body + olen - 2)[ood]
    out[at] = 0x28
    out[at + 1] = 1
