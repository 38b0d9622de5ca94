"""Prints the speed of the metrics library: scoring throughput and scene-bootstrap time.

    PYTHONPATH=. python benchmarks/bench_metrics.py                 # N = 1,000,000, K = 5, T = 25
    PYTHONPATH=. python benchmarks/bench_metrics.py --n 200000      # smaller

Scoring = every per-request metric (official and extensions) plus the R-AUC of each of them under one U,
on float32 trajectories, weights and U (ground truth float64, as the loaders produce it). The Waymo,
calibration and energy-score extensions are also timed on their own: their share of the per-request pass
(the mode spread of the energy score and the Waymo matches, as standalone functions) and the subset figures
of one subset (Waymo mAP and soft mAP, mode ECE, Spearman, OOD PR-AUC). A plain loop
over requests in the style of the Shifts devkit is timed on a subset for comparison. Timings are the best
of ``--repeats`` runs. The machine's other load is not controlled, so the load average is printed, and
so is the CPU time the run used (all its threads): requests per CPU-second is what one otherwise idle
core would deliver.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy.special import logsumexp

from benchmark.metrics import (
    WAYMO,
    mode_spread,
    per_request_metrics,
    r_auc_many,
    scene_bootstrap,
    score_requests,
    sort_uncertainty,
)
from benchmark.metrics.waymo import matches_at
from benchmark.subset_figures import figure_inputs, subset_figures


def devkit_style_loop(trajectories, weights, ground_truth) -> dict[str, list[float]]:
    """One request at a time with NumPy, as ``ysdc_dataset_api.evaluation`` scores a submission."""
    out: dict[str, list[float]] = {}
    t_steps = ground_truth.shape[1]
    for pred, w, truth in zip(trajectories, weights, ground_truth):
        pred = pred.astype(np.float64)
        w = w.astype(np.float64)
        dist = np.linalg.norm(truth - pred, axis=-1)  # (K, T)
        ade, fde = dist.mean(axis=-1), dist[:, -1]
        top = np.argmax(w)
        with np.errstate(divide="ignore"):
            ll = logsumexp(np.log(w) - t_steps * np.log(2 * np.pi) - 0.5 * np.sum(dist**2, axis=-1))
        row = {
            "min_ade": ade.min(), "min_fde": fde.min(), "avg_ade": ade.mean(), "avg_fde": fde.mean(),
            "top1_ade": ade[top], "top1_fde": fde[top], "weighted_ade": w @ ade, "weighted_fde": w @ fde,
            "log_likelihood": ll, "cnll": -ll - t_steps * np.log(2 * np.pi),
        }
        for name, value in row.items():
            out.setdefault(name, []).append(float(value))
    return out


def extension_timings(trajectories, weights, truth, uncertainty, repeats: int, pass_s: float) -> None:
    """Prints the time of the Waymo, calibration and energy-score extensions, against the per-request pass."""
    n = len(truth)
    is_ood = np.arange(n) % 3 == 0

    def in_pass():  # what they add to the per-request pass, chunk by chunk as the pass runs them
        for s in range(0, n, 8192):
            mode_spread(trajectories[s : s + 8192], weights[s : s + 8192])
            matches_at(trajectories[s : s + 8192], truth[s : s + 8192], WAYMO.horizons)

    in_pass_s, in_pass_cpu, _ = best_of(repeats, in_pass)
    scores = score_requests(trajectories, weights, truth)

    def figures():  # one subset's figures, from the pass's output
        inputs = figure_inputs(weights, None, scores.hit_mode, scores.waymo_matches, truth)
        order = sort_uncertainty(uncertainty)
        return subset_figures(inputs, np.ones(n, dtype=bool), scores.values, uncertainty.astype(np.float64), order,
                              is_ood)

    figures_s, figures_cpu, _ = best_of(repeats, figures)
    print(
        f"  extensions: mode spread + Waymo matches as standalone functions {in_pass_s:.2f} s "
        f"({in_pass_cpu:.2f} CPU-s), {in_pass_s / pass_s:.2f}x the whole per-request pass ({pass_s:.2f} s, which "
        f"includes them); subset figures of the full set {figures_s:.2f} s ({figures_cpu:.2f} CPU-s)"
    )


def best_of(repeats: int, fn) -> tuple[float, float, object]:
    """Best wall-clock seconds of ``repeats`` calls, the least CPU seconds (all threads), the last result."""
    best, best_cpu, result = float("inf"), float("inf"), None
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = fn()
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - start_cpu)
    return best, best_cpu, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=1_000_000, help="requests to score")
    parser.add_argument("--k", type=int, default=5, help="modes per request")
    parser.add_argument("--t", type=int, default=25, help="future steps")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts to time")
    parser.add_argument("--chunk-sizes", type=int, nargs="*", default=[2048, 4096, 8192, 16384],
                        help="chunk sizes to compare (one worker, on at most 200,000 requests)")
    parser.add_argument("--loop-n", type=int, default=2000, help="requests for the devkit-style loop")
    parser.add_argument("--boot-n", type=int, default=500_000, help="requests in the bootstrap timing")
    parser.add_argument("--boot-scenes", type=int, default=40_000, help="scenes in the bootstrap timing")
    parser.add_argument("--boot-resamples", type=int, default=1000)
    parser.add_argument("--boot-workers", type=int, default=2, help="threads for the bootstrap R-AUC")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    rng = np.random.default_rng(args.seed)
    n, k, t = args.n, args.k, args.t
    truth = np.cumsum(rng.normal(scale=0.5, size=(n, t, 2)), axis=1)
    trajectories = rng.standard_normal((n, k, t, 2), dtype=np.float32)
    trajectories += truth[:, None].astype(np.float32)
    weights = rng.dirichlet(np.ones(k), size=n).astype(np.float32)
    uncertainty = rng.random(n, dtype=np.float32)
    print(f"cpus {os.cpu_count()}, load average {os.getloadavg()[0]:.2f} at start")
    print(f"scoring N = {n:,} requests, K = {k}, T = {t}: {trajectories.nbytes / 2**30:.2f} GiB of float32 modes")

    def score(workers: int):
        values = per_request_metrics(trajectories, weights, truth, workers=workers)
        return values, r_auc_many(values, uncertainty)

    for workers in args.workers:
        seconds, cpu_s, (values, _) = best_of(args.repeats, lambda w=workers: score(w))
        per_request_s, _, _ = best_of(1, lambda w=workers: per_request_metrics(trajectories, weights, truth, workers=w))
        print(
            f"  workers={workers}: {n / seconds:,.0f} requests/s for all {len(values)} metrics + their R-AUC "
            f"({seconds:.2f} s wall, per-request metrics alone {per_request_s:.2f} s; "
            f"{n / cpu_s:,.0f} requests per CPU-second)"
        )
    extension_timings(trajectories, weights, truth, uncertainty, args.repeats, per_request_s)
    sweep_n = min(n, 200_000)
    for chunk_size in args.chunk_sizes:
        for workers in sorted({1, args.workers[-1]}):
            chunk_s, chunk_cpu, _ = best_of(
                args.repeats,
                lambda c=chunk_size, w=workers: per_request_metrics(
                    trajectories[:sweep_n], weights[:sweep_n], truth[:sweep_n], chunk_size=c, workers=w
                ),
            )
            print(
                f"  chunk_size={chunk_size}: {sweep_n / chunk_s:,.0f} requests/s "
                f"({sweep_n / chunk_cpu:,.0f} per CPU-second), per-request metrics, workers={workers}"
            )
    m = min(args.loop_n, n)
    loop_s, loop_cpu, loop = best_of(1, lambda: devkit_style_loop(trajectories[:m], weights[:m], truth[:m]))
    _, _, fast = best_of(1, lambda: per_request_metrics(trajectories[:m], weights[:m], truth[:m]))
    worst = max(float(np.max(np.abs(np.array(loop[name]) - fast[name]))) for name in loop)
    print(
        f"  devkit-style loop: {m / loop_s:,.0f} requests/s ({m / loop_cpu:,.0f} per CPU-second) for the 10 "
        f"official metrics alone; all metrics + R-AUC at workers={args.workers[-1]} are "
        f"{n / seconds / (m / loop_s):,.0f}x faster in wall time, {(n / cpu_s) / (m / loop_cpu):,.0f}x "
        f"per CPU-second (largest difference {worst:.1e} on those {m} requests)"
    )

    nb, g = args.boot_n, args.boot_scenes
    groups = np.sort(rng.integers(0, g, size=nb))
    means = {f"metric_{i}": rng.gamma(2.0, size=nb) for i in range(10)}
    cnll = rng.gamma(3.0, size=nb)
    u = cnll + rng.normal(size=nb)
    boot_s, boot_cpu, result = best_of(
        1,
        lambda: scene_bootstrap(
            groups, means=means, r_auc_errors={"cnll": cnll}, uncertainty=u, n_resamples=args.boot_resamples,
            seed=1, workers=args.boot_workers,
        ),
    )
    means_s, means_cpu, _ = best_of(
        1, lambda: scene_bootstrap(groups, means=means, n_resamples=args.boot_resamples, seed=1)
    )
    print(
        f"scene bootstrap, N = {nb:,}, {result.n_scenes:,} scenes, {args.boot_resamples} resamples: "
        f"10 means + cNLL R-AUC {boot_s:.2f} s wall / {boot_cpu:.2f} CPU-s with workers={args.boot_workers} "
        f"(10 means alone {means_s:.2f} s / {means_cpu:.2f} CPU-s)"
    )
    print(f"load average {os.getloadavg()[0]:.2f} at end")


if __name__ == "__main__":
    main()
