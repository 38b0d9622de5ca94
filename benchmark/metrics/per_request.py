"""Every per-request metric of a submission in one chunked, vectorised pass.

Official metrics (``docs/metrics.md`` "Per-request metrics", the Shifts devkit ``ysdc_dataset_api/evaluation``),
with ADE_k, FDE_k as in :mod:`benchmark.metrics.displacement` and only valid (unmasked) modes taking part:

    min_ade, min_fde            min_k ADE_k, min_k FDE_k                                  metres, lower better
    avg_ade, avg_fde            plain mean over the valid modes (zero-weight modes count)  metres, lower better
    top1_ade, top1_fde          the mode of largest weight; on a tie the lowest mode index metres, lower better
    weighted_ade, weighted_fde  sum_k w_k ADE_k (resp. FDE_k), weights as submitted        metres, lower better
    log_likelihood              logsumexp_k [log w_k - sum_t (log(2 pi) + d_kt^2 / 2)]    nats, HIGHER better
    cnll                        -log sum_k w_k exp(-1/2 sum_t d_kt^2) = -LL - T log(2 pi)  nats, lower better

(sigma = 1; the likelihood sums, not averages, over the T steps.) Extensions, not part of the official
scorer:

    miss_rate_2m                1.0 where min_fde > 2.0 m, else 0.0 (its mean is the miss rate)
    brier_min_fde               min_fde + (1 - w_j)^2, j the valid mode of least FDE (lowest index on a tie)
    min_ade_{h}s, min_fde_{h}s  minADE over the first 5h steps and minFDE at step 5h, h = 1 .. 5 seconds
    waymo_miss_rate_{h}s        1.0 where no valid mode matches at h = 3, 5 s by Waymo's speed-scaled rule
                                (:mod:`benchmark.metrics.waymo`)
    energy_score                sum_k w_k ||x_k - y|| - sum_{a<b} w_a w_b ||x_a - x_b||, flattened T x 2
                                (:mod:`benchmark.metrics.energy`), metres
    mode_brier                  sum_k (w_k - [k = hit])^2, the hit the valid mode of least ADE (lowest
                                index on a tie) (:mod:`benchmark.metrics.calibration`)

Weights are used exactly as given: no softmax, no renormalisation. A weight of zero is legal; its mode then
adds ``log 0 = -inf`` inside the logsumexp, which is handled without floating-point warnings.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from benchmark.metrics._checks import MetricInputError
from benchmark.metrics.displacement import HORIZONS_S, check_shapes, horizon_steps
from benchmark.metrics.energy import spread_of_block
from benchmark.metrics.waymo import WAYMO, horizons_for, matches_at

OFFICIAL_METRICS = (
    "min_ade",
    "min_fde",
    "avg_ade",
    "avg_fde",
    "top1_ade",
    "top1_fde",
    "weighted_ade",
    "weighted_fde",
    "log_likelihood",
    "cnll",
)
MISS_THRESHOLD_M = 2.0  # the extension's miss radius
EXTENSION_METRICS = (
    "miss_rate_2m",
    "brier_min_fde",
    *(f"min_ade_{h}s" for h in HORIZONS_S),
    *(f"min_fde_{h}s" for h in HORIZONS_S),
    *(f"waymo_miss_rate_{h.horizon_s}s" for h in WAYMO.horizons),
    "energy_score",
    "mode_brier",
)
LOWER_IS_BETTER = MappingProxyType({name: name != "log_likelihood" for name in OFFICIAL_METRICS + EXTENSION_METRICS})
"""Direction of every metric: True where a smaller value is better (all but ``log_likelihood``)."""

LOG_2PI = math.log(2.0 * math.pi)  # log(2 pi sigma^2) with sigma = 1: one 2-D Gaussian step


def metric_names(num_steps: int) -> tuple[str, ...]:
    """The keys :func:`per_request_metrics` returns for trajectories of ``num_steps`` steps.

    All official metrics, ``miss_rate_2m``, ``brier_min_fde``, the per-horizon metrics and the Waymo miss
    rates of the horizons that fit (all of them for T = 25), ``energy_score`` and ``mode_brier``.
    """
    hs = horizon_steps(num_steps)
    return (
        OFFICIAL_METRICS
        + ("miss_rate_2m", "brier_min_fde")
        + tuple(f"min_ade_{h}s" for h in hs)
        + tuple(f"min_fde_{h}s" for h in hs)
        + tuple(f"waymo_miss_rate_{h.horizon_s}s" for h in horizons_for(num_steps))
        + ("energy_score", "mode_brier")
    )


@dataclass(frozen=True, eq=False)
class RequestScores:
    """What :func:`score_requests` computes: the per-request metrics and what the subset figures need.

    Attributes:
        values: every per-request metric, (N,) float64 each, keyed by :func:`metric_names`.
        hit_mode: (N,) int64, each request's valid mode of least ADE (the lowest index on a tie).
        waymo_matches: horizon (s) -> (N, K) bool, the modes that match by Waymo's rule
            (:func:`benchmark.metrics.waymo.mode_matches`), for the horizons that fit.
    """

    values: dict[str, np.ndarray]
    hit_mode: np.ndarray
    waymo_matches: dict[int, np.ndarray]


def per_request_metrics(
    trajectories: np.ndarray,
    weights: np.ndarray,
    ground_truth: np.ndarray,
    mode_mask: np.ndarray | None = None,
    *,
    chunk_size: int = 8192,
    workers: int = 1,
) -> dict[str, np.ndarray]:
    """Scores every request: one value per request for every official and extension metric.

    Requests are processed ``chunk_size`` at a time in float64 (inputs may be float32), laid out with the
    requests innermost so that every sum or minimum over steps and modes is one vectorised operation
    across the chunk; no Python loop runs per request. Every sum runs left to right (over steps, then
    over modes), or over one request's own modes, so results are bitwise the same for every
    ``chunk_size`` and ``workers``.

    Args:
        trajectories: (N, K, T, 2) predicted positions, metres, agent frame. Padded modes may hold anything.
        weights: (N, K) mode weights, non-negative and summing to 1 over the valid modes (not checked).
        ground_truth: (N, T, 2) observed positions, metres.
        mode_mask: (N, K) bool, True for real modes; None means all K are real. A masked mode never
            counts: not in a min, an average, top1, weighted sums nor the likelihood.
        chunk_size: requests per chunk; the float64 working memory is about ``12 * K * T * chunk_size``
            bytes per worker (12 MB for K = 5, T = 25 at the default). Each chunk costs a fixed number
            of NumPy calls, which hold the GIL, so larger chunks let threads overlap better, up to the
            point where a chunk leaves the cache (measured figures in ``docs/metrics.md``, "Speed").
        workers: threads scoring chunks in parallel (NumPy releases the GIL in its loops); the result does
            not depend on it.

    Returns:
        dict of (N,) float64 arrays keyed by :func:`metric_names` ``(T)``, in that order. Directions are in
        :data:`LOWER_IS_BETTER`.

    Raises:
        MetricInputError: shapes disagree, ``chunk_size``/``workers`` < 1, or a request has no valid mode.
    """
    return score_requests(trajectories, weights, ground_truth, mode_mask, chunk_size=chunk_size,
                          workers=workers).values


def score_requests(
    trajectories: np.ndarray,
    weights: np.ndarray,
    ground_truth: np.ndarray,
    mode_mask: np.ndarray | None = None,
    *,
    chunk_size: int = 8192,
    workers: int = 1,
) -> RequestScores:
    """:func:`per_request_metrics` with each request's hit mode and the Waymo matches of every mode.

    Arguments and errors as :func:`per_request_metrics`.
    """
    traj = np.asarray(trajectories)
    w = np.asarray(weights)
    gt = np.asarray(ground_truth)
    mask = None if mode_mask is None else np.asarray(mode_mask)
    n, k, t = check_shapes(traj, gt, w, mask)
    mask = _checked_options(mask, chunk_size, workers)
    hsteps = horizon_steps(t)
    steps = sorted(set(hsteps.values()) | {t})  # step counts whose ADE and FDE are needed, ending with T
    scores = RequestScores({name: np.empty(n, dtype=np.float64) for name in metric_names(t)},
                           np.empty(n, dtype=np.int64),
                           {h.horizon_s: np.empty((n, k), dtype=bool) for h in horizons_for(t)})
    starts = list(range(0, n, chunk_size))
    workers = min(int(workers), max(1, len(starts)))
    waymo_steps = [h.steps - 1 for h in horizons_for(t)]

    def work(first: int) -> None:
        bufs = _Buffers(min(chunk_size, n), k, t, len(steps))
        for s in starts[first::workers]:
            e = s + chunk_size
            chunk_mask = None if mask is None else mask[s:e]
            values, hit, at_horizons = _score_chunk(traj[s:e], w[s:e], gt[s:e], chunk_mask, bufs, steps, hsteps,
                                                    waymo_steps)
            for name, arr in scores.values.items():
                if name in values:
                    arr[s:e] = values[name]
            scores.hit_mode[s:e] = hit
            for h, matches in matches_at(None, gt[s:e], horizons_for(t), chunk_mask, displacement=at_horizons).items():
                scores.waymo_matches[h][s:e] = matches
                scores.values[f"waymo_miss_rate_{h}s"][s:e] = ~matches.any(axis=1)

    if workers == 1:
        work(0)
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(work, range(workers)))
    return scores


def _checked_options(mask: np.ndarray | None, chunk_size: int, workers: int) -> np.ndarray | None:
    """The mode mask to use (None when every mode is real), after checking the options and the mask."""
    for name, value in (("chunk_size", chunk_size), ("workers", workers)):
        if int(value) != value or value < 1:
            raise MetricInputError(f"{name} must be a positive integer; got {value!r}")
    if mask is None:
        return None
    empty = ~mask.any(axis=1)
    if empty.any():
        rows = np.flatnonzero(empty)
        shown = ", ".join(str(i) for i in rows[:5]) + (", ..." if rows.size > 5 else "")
        raise MetricInputError(f"every request needs at least one valid mode; {rows.size} have none (index {shown})")
    return None if mask.all() else mask


_BLOCK = 256  # requests per staged block: its float64 working set stays inside L2


class _Buffers:
    """Scratch space of one worker, reused for every chunk (flat, so any chunk length is contiguous)."""

    def __init__(self, capacity: int, k: int, t: int, n_steps: int) -> None:
        self.dist = np.empty(k * t * capacity)
        self.per_mode = np.empty((2 * n_steps + 1) * k * capacity)
        block = min(capacity, _BLOCK)
        self.stage = np.empty(block * k * t * 2)
        self.stage_truth = np.empty(block * k * t * 2)
        self.stage_d2 = np.empty(block * k * t)


def _squared_distances(dist: np.ndarray, p: np.ndarray, g: np.ndarray, invalid: np.ndarray | None,
                       bufs: _Buffers, weights: np.ndarray, spread: np.ndarray,
                       capture: tuple[list[int], np.ndarray]) -> None:
    """``dist[k, t, i] = ||p[i, k, t] - g[i, t]||^2`` in float64, block by block, ``spread`` (c,) the
    weighted distances between modes of the energy score (:func:`benchmark.metrics.energy.spread_of_block`),
    and ``capture = (steps, out)``: ``out[i, k, j] = p[i, k, steps[j]] - g[i, steps[j]]``.

    Each block is cast, subtracted and squared in the input layout, on same-shape contiguous arrays
    (NumPy's fastest loops), and only the squared distances are written transposed, requests
    innermost; the block stays in cache throughout. Padded modes (``invalid``, (c, K)) get a
    distance of 0, so nothing they hold raises a warning; ``weights`` (c, K) are 0 there.
    """
    c, k, t, _ = p.shape
    for a in range(0, c, _BLOCK):
        b = min(c, a + _BLOCK) - a
        diff = bufs.stage[: b * k * t * 2].reshape(b, k, t, 2)
        truth = bufs.stage_truth[: b * k * t * 2].reshape(b, k, t, 2)
        np.copyto(diff, p[a : a + b])  # float32 -> float64
        np.copyto(truth, g[a : a + b, None])  # the truth once per mode
        diff -= truth
        if invalid is not None:
            diff[invalid[a : a + b]] = 0.0
        spread[a : a + b] = spread_of_block(diff.reshape(b, k, t * 2), weights[a : a + b])
        capture[1][a : a + b] = diff[:, :, capture[0]]
        np.square(diff, out=diff)
        d2 = bufs.stage_d2[: b * k * t].reshape(b, k, t)
        np.add(diff[..., 0], diff[..., 1], out=d2)  # dx*dx + dy*dy
        np.copyto(dist[:, :, a : a + b], d2.transpose(1, 2, 0))


def _sum_rows(x: np.ndarray) -> np.ndarray:
    """``x[0] + x[1] + ...`` strictly left to right, by elementwise additions only.

    ``ndarray.sum`` switches to pairwise summation when the reduced axis ends up innermost (e.g. in a
    chunk of one request), which would make the last bits depend on the chunk length.
    """
    total = x[0].copy()
    for row in x[1:]:
        total += row
    return total


def _first_extreme(x: np.ndarray, largest: bool) -> np.ndarray:
    """Per column of (K, c) ``x``, the row of its largest (else smallest) value, the first on a tie:
    ``argmax``/``argmin`` over axis 0, by elementwise comparisons (several times faster on this layout)."""
    best = x[0].copy()
    index = np.zeros(x.shape[1], dtype=np.intp)
    better = np.greater if largest else np.less
    for row in range(1, x.shape[0]):
        update = better(x[row], best)
        index[update] = row
        np.copyto(best, x[row], where=update)
    return index


def _score_chunk(
    p: np.ndarray,
    w: np.ndarray,
    g: np.ndarray,
    mask: np.ndarray | None,
    bufs: _Buffers,
    steps: list[int],
    horizons: dict[int, int],
    waymo_steps: list[int],
) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """All metrics of one chunk of c requests but the Waymo miss rates, the (c,) hit modes, and the
    (c, K, len(waymo_steps), 2) displacements of the modes at the 0-based ``waymo_steps``; see
    :func:`score_requests`.

    ``steps`` are the step counts, ending with T, at which ADE and FDE are taken; ``horizons`` maps each
    per-horizon extension (seconds) to its entry of ``steps``.
    """
    c, k, t, _ = p.shape
    n_steps = len(steps)
    # Layout (K, T, c): requests innermost, so every operation over steps or modes is vectorised
    # across the chunk.
    invalid_rows = None if mask is None else ~mask  # (c, K)
    invalid = None if mask is None else np.ascontiguousarray(invalid_rows.T)  # (K, c)
    dist = bufs.dist[: k * t * c].reshape(k, t, c)
    wt = np.array(w.T, dtype=np.float64)  # (K, c)
    if invalid is not None:
        wt[invalid] = 0.0  # padded modes then add exactly 0 to every sum below
    spread = np.empty(c)
    at_steps = np.empty((c, k, len(waymo_steps), 2))
    _squared_distances(dist, p, g, invalid_rows, bufs, wt.T, spread, (waymo_steps, at_steps))
    pm = bufs.per_mode[: (2 * n_steps + 1) * k * c].reshape(2 * n_steps + 1, k, c)
    ade, fde, sq_sum = pm[:n_steps], pm[n_steps : 2 * n_steps], pm[2 * n_steps]
    _mode_errors(dist, steps, ade, fde, sq_sum)
    n_valid, min_ade_steps, min_fde_steps, top1, best_fde = _chosen_modes(ade, fde, wt, invalid)
    ade_t, fde_t = ade[-1], fde[-1]  # whole horizon, (K, c)
    cols = np.arange(c)
    min_fde = min_fde_steps[-1]

    log_w = np.log(wt, out=np.full_like(wt, -np.inf), where=wt > 0)
    log_w -= 0.5 * sq_sum  # a_k = log w_k - 1/2 sum_t d_kt^2
    lse = _logsumexp_over_modes(log_w)
    w_best = wt[best_fde, cols]
    values = {
        "min_ade": min_ade_steps[-1],
        "min_fde": min_fde,
        "avg_ade": _sum_rows(ade_t) / n_valid,
        "avg_fde": _sum_rows(fde_t) / n_valid,
        "top1_ade": ade_t[top1, cols],
        "top1_fde": fde_t[top1, cols],
        "weighted_ade": _sum_rows(wt * ade_t),
        "weighted_fde": _sum_rows(wt * fde_t),
        "log_likelihood": lse - t * LOG_2PI,
        "cnll": 0.0 - lse,  # 0.0 - x keeps an exact zero positive
        "miss_rate_2m": (min_fde > MISS_THRESHOLD_M).astype(np.float64),
        "brier_min_fde": min_fde + (1.0 - w_best) ** 2,
    }
    for h, step in horizons.items():
        values[f"min_ade_{h}s"] = min_ade_steps[steps.index(step)]
        values[f"min_fde_{h}s"] = min_fde_steps[steps.index(step)]
    hit = _first_extreme(ade_t if invalid is None else np.where(invalid, np.inf, ade_t), largest=False)
    values["energy_score"] = _sum_rows(wt * np.sqrt(sq_sum)) - spread
    off = wt.copy()
    off[hit, cols] -= 1.0  # w_k - [k = hit]
    values["mode_brier"] = _sum_rows(off * off)
    return values, hit, at_steps


def _mode_errors(dist: np.ndarray, steps: list[int], ade: np.ndarray, fde: np.ndarray, sq_sum: np.ndarray) -> None:
    """Per mode, from (K, T, c) squared distances ``dist``: ``sq_sum`` (K, c) = sum_t d^2, and ADE and
    FDE (each (len(steps), K, c)) over the first ``steps[s]`` steps. ``dist`` is left holding d, metres."""
    t = dist.shape[1]
    np.copyto(sq_sum, dist[:, 0])
    for j in range(1, t):
        np.add(sq_sum, dist[:, j], out=sq_sum)  # sum_t d^2, left to right like every sum here
    np.sqrt(dist, out=dist)  # now d, metres: the same rounding as np.linalg.norm
    total = dist[:, 0].copy()  # sum of d over the first j + 1 steps
    si = 0
    for j in range(t):
        if j:
            total += dist[:, j]
        if j + 1 == steps[si]:
            np.divide(total, j + 1, out=ade[si])
            np.copyto(fde[si], dist[:, j])
            si += 1


def _chosen_modes(
    ade: np.ndarray, fde: np.ndarray, wt: np.ndarray, invalid: np.ndarray | None
) -> tuple[np.ndarray | int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What picks among the valid modes: their count, min ADE and min FDE at every step count
    ((len(steps), c) each), the top-weight mode and the mode of least final FDE ((c,) each, the first on
    a tie). ``invalid`` (K, c) marks padded modes, whose weights ``wt`` are already 0."""
    if invalid is not None:
        n_valid = wt.shape[0] - invalid.sum(axis=0)
        min_ade_steps = np.where(invalid, np.inf, ade).min(axis=1)
        fde_for_min = np.where(invalid, np.inf, fde)
        min_fde_steps = fde_for_min.min(axis=1)
        weight_for_max = np.where(invalid, -np.inf, wt)
        fde_for_min = fde_for_min[-1]
    else:
        n_valid = wt.shape[0]
        min_ade_steps = ade.min(axis=1)
        min_fde_steps = fde.min(axis=1)
        weight_for_max = wt
        fde_for_min = fde[-1]
    top1 = _first_extreme(weight_for_max, largest=True)  # the first index on a tie
    best_fde = _first_extreme(fde_for_min, largest=False)
    return n_valid, min_ade_steps, min_fde_steps, top1, best_fde


def _logsumexp_over_modes(a: np.ndarray) -> np.ndarray:
    """``log sum_k exp(a[k])`` per column of (K, c) ``a``, shifted by the column maximum as
    ``scipy.special.logsumexp`` is; a column of only ``-inf`` gives ``-inf`` without a warning."""
    top = a.max(axis=0)
    shift = np.where(np.isfinite(top), top, 0.0)
    total = _sum_rows(np.exp(a - shift))
    log_total = np.log(total, out=np.full_like(total, -np.inf), where=total > 0)
    return log_total + shift
