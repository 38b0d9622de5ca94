"""Slow, independent reference implementations written straight from the definitions of docs/metrics.md.

One request at a time, in plain Python floats where possible, explicit sorts and explicit tie groups,
``scipy.special.logsumexp`` for the likelihood. Nothing here is shared with ``benchmark.metrics``: the
tests compare the two on seeded random inputs.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
from scipy.special import logsumexp

LOG_2PI = math.log(2 * math.pi)


def reference_request(traj, weights, truth, valid=None) -> dict[str, float]:
    """Every metric of one request: traj (K, T, 2), weights (K,), truth (T, 2), valid (K,) bool."""
    k_all, t_steps, _ = traj.shape
    modes = [k for k in range(k_all) if valid is None or valid[k]]
    dist = {}
    for k in modes:
        row = []
        for t in range(t_steps):
            dx = float(traj[k, t, 0]) - float(truth[t, 0])
            dy = float(traj[k, t, 1]) - float(truth[t, 1])
            row.append(math.sqrt(dx * dx + dy * dy))
        dist[k] = row
    w = {k: float(weights[k]) for k in modes}
    ade = {k: sum(dist[k]) / t_steps for k in modes}
    fde = {k: dist[k][-1] for k in modes}
    top = max(modes, key=lambda k: (w[k], -k))  # largest weight, then lowest index
    exponents = []
    for k in modes:
        log_w = math.log(w[k]) if w[k] > 0 else -math.inf
        exponents.append(log_w - sum(LOG_2PI + d * d / 2.0 for d in dist[k]))
    ll = float(logsumexp(exponents))
    min_fde = min(fde.values())
    best = min(modes, key=lambda k: (fde[k], k))
    out = {
        "min_ade": min(ade.values()),
        "min_fde": min_fde,
        "avg_ade": sum(ade.values()) / len(modes),
        "avg_fde": sum(fde.values()) / len(modes),
        "top1_ade": ade[top],
        "top1_fde": fde[top],
        "weighted_ade": sum(w[k] * ade[k] for k in modes),
        "weighted_fde": sum(w[k] * fde[k] for k in modes),
        "log_likelihood": ll,
        "cnll": -ll - t_steps * LOG_2PI,
        "miss_rate_2m": 1.0 if min_fde > 2.0 else 0.0,
        "brier_min_fde": min_fde + (1.0 - w[best]) ** 2,
    }
    for h in range(1, 6):
        steps = 5 * h
        if steps <= t_steps:
            out[f"min_ade_{h}s"] = min(sum(dist[k][:steps]) / steps for k in modes)
            out[f"min_fde_{h}s"] = min(dist[k][steps - 1] for k in modes)
    for horizon_s, steps, lateral, longitudinal in WAYMO_HORIZONS:
        if steps <= t_steps:
            hits = [reference_waymo_match(traj[k], truth, steps, lateral, longitudinal) for k in modes]
            out[f"waymo_miss_rate_{horizon_s}s"] = 0.0 if any(hits) else 1.0
    out["energy_score"] = reference_energy_score([traj[k] for k in modes], [w[k] for k in modes], truth)
    hit = min(modes, key=lambda k: (ade[k], k))
    out["mode_brier"] = sum((w[k] - (1.0 if k == hit else 0.0)) ** 2 for k in modes)
    return out


# (horizon s, step count, lateral m, longitudinal m): Waymo's challenge thresholds at 3 s and 5 s
WAYMO_HORIZONS = ((3, 15, 1.0, 2.0), (5, 25, 1.8, 3.6))


def reference_speed_scale(speed, lower=1.4, upper=11.0, scale_lower=0.5, scale_upper=1.0) -> float:
    if speed < lower:
        return scale_lower
    if speed > upper:
        return scale_upper
    return scale_lower + (scale_upper - scale_lower) * (speed - lower) / (upper - lower)


def reference_heading(truth, index, baseline=0.5) -> float:
    """Direction from the latest earlier position (the origin first) at least ``baseline`` metres away."""
    points = [(0.0, 0.0)] + [(float(x), float(y)) for x, y in truth[:index]]
    x, y = float(truth[index][0]), float(truth[index][1])
    for px, py in reversed(points):
        if math.hypot(x - px, y - py) >= baseline:
            return math.atan2(y - py, x - px)
    return 0.0


def reference_waymo_match(mode, truth, steps, lateral, longitudinal, **scale) -> bool:
    """One mode (T, 2) against the truth (T, 2) at a step count, by Waymo's rotated, speed-scaled box."""
    s = steps - 1
    speed = math.hypot(float(truth[0][0]), float(truth[0][1])) / 0.2
    factor = reference_speed_scale(speed, **scale)
    h = reference_heading(truth, s)
    dx, dy = float(mode[s][0]) - float(truth[s][0]), float(mode[s][1]) - float(truth[s][1])
    along = dx * math.cos(h) + dy * math.sin(h)
    across = -dx * math.sin(h) + dy * math.cos(h)
    return abs(across) / factor <= lateral and abs(along) / factor <= longitudinal


def reference_energy_score(modes, weights, truth) -> float:
    """E||X - y|| - 1/2 E||X - X'|| over all ordered pairs of modes, norms over the flattened T x 2."""
    def norm(a, b):
        return math.sqrt(sum((float(p) - float(q)) ** 2 for p, q in zip(np.ravel(a), np.ravel(b))))
    first = sum(w * norm(m, truth) for m, w in zip(modes, weights))
    second = sum(wa * wb * norm(a, b) for a, wa in zip(modes, weights) for b, wb in zip(modes, weights))
    return first - second / 2.0


def reference_metrics(trajectories, weights, ground_truth, mode_mask=None) -> dict[str, np.ndarray]:
    """:func:`reference_request` for every request, stacked per metric."""
    rows = [
        reference_request(trajectories[i], weights[i], ground_truth[i], None if mode_mask is None else mode_mask[i])
        for i in range(trajectories.shape[0])
    ]
    return {name: np.array([row[name] for row in rows]) for name in rows[0]}


def _grouped(errors, uncertainty) -> list[float]:
    groups = defaultdict(list)
    for e, u in zip(errors, uncertainty):
        groups[float(u)].append(float(e))
    return [sum(groups[float(u)]) / len(groups[float(u)]) for u in uncertainty]


def reference_retention_curve(errors, uncertainty) -> list[float]:
    """N + 1 points: point j keeps the N - j most certain requests, tie groups averaged, divided by N."""
    n = len(errors)
    grouped = _grouped(errors, uncertainty)
    ascending = sorted(range(n), key=lambda i: float(uncertainty[i]))
    return [sum(grouped[i] for i in ascending[: n - j]) / n for j in range(n + 1)]


def reference_r_auc(errors, uncertainty) -> float:
    points = reference_retention_curve(errors, uncertainty)
    return sum(points) / len(points)


def reference_f_beta(errors, uncertainty, threshold=1.0, beta=1.0, group_ties=False):
    """(f_auc, f95, curve) with the official retention order, or tie groups counted fractionally."""
    n = len(errors)
    acceptable = [1.0 if float(e) <= threshold else 0.0 for e in errors]
    if group_ties:
        acceptable = _grouped(acceptable, uncertainty)
        ordered = sorted(range(n), key=lambda i: float(uncertainty[i]))
    else:
        # ascending U; among equal U the request later in the input is retained first
        ordered = sorted(range(n), key=lambda i: (float(uncertainty[i]), -i))
    total = sum(acceptable)
    curve = [0.0]
    for r in range(1, n + 1):
        tp = sum(acceptable[i] for i in ordered[:r])
        if total == 0:
            curve.append(math.nan)
            continue
        p, rec = tp / r, tp / total
        curve.append((1 + beta**2) * p * rec / (beta**2 * p + rec + 1e-10))
    if total == 0:
        return math.nan, math.nan, curve
    x = [r / (n + 1) for r in range(n + 1)]
    area = sum((x[r + 1] - x[r]) * (curve[r] + curve[r + 1]) / 2 for r in range(n))
    return area, curve[int(0.95 * (n + 1))], curve


def reference_roc_auc(uncertainty, is_ood) -> float:
    """Probability that a shifted request has the higher U, ties counting one half (pairwise loop)."""
    pos = [float(u) for u, o in zip(uncertainty, is_ood) if o]
    neg = [float(u) for u, o in zip(uncertainty, is_ood) if not o]
    if not pos or not neg:
        return math.nan
    wins = sum(1.0 if p > q else 0.5 if p == q else 0.0 for p in pos for q in neg)
    return wins / (len(pos) * len(neg))
