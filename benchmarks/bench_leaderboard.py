"""Time a leaderboard of 10 synthetic submissions of 100,000 requests each, with intervals and the report.

Usage:
    python benchmarks/bench_leaderboard.py [--submissions 10] [--requests 100000] [--resamples 1000]

Writes a synthetic ground truth and submissions (the truth plus noise of increasing size, three
modes) to a temporary folder, then times ``leaderboard()`` (loading, scoring with scene-bootstrap
intervals, ranking and paired tests) and ``write_report()`` (figures, HTML, CSV, JSON, Markdown),
first with an empty cache and then again with the cache filled. Prints the figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmark.formats import GroundTruth, Submission, save_ground_truth, save_submission
from benchmark.formats.types import HORIZON_STEPS
from benchmark.leaderboard import LeaderboardConfig, leaderboard
from benchmark.report.writers import write_report

PER_SCENE = 5
MODES = 3


def synthetic_ground_truth(n: int, rng: np.random.Generator) -> GroundTruth:
    """``n`` requests in scenes of PER_SCENE, about 30% of the scenes shifted, with scene tags."""
    n_scenes = -(-n // PER_SCENE)
    scene = np.repeat(np.array([f"s{i:06d}" for i in range(n_scenes)]), PER_SCENE)[:n]
    shifted_scene = rng.random(n_scenes) < 0.3
    is_ood = np.repeat(shifted_scene, PER_SCENE)[:n]
    t = np.arange(1, HORIZON_STEPS + 1) * 0.2
    speed = rng.uniform(0.0, 15.0, n)
    trajectory = np.stack([speed[:, None] * t, rng.normal(0, 0.03, (n, 1)) * (speed[:, None] * t) ** 2], axis=-1)
    tags = {"track": np.where(is_ood, "AnnArbor", "Moscow"),
            "precipitation": np.repeat(rng.choice(["kNoPrecipitation", "kRain", "kSnow"], n_scenes), PER_SCENE)[:n],
            "day_time": np.repeat(rng.choice(["kMorning", "kAfternoon", "kNight"], n_scenes), PER_SCENE)[:n],
            "kMoveForward": rng.random(n) < 0.8, "kMoveLeft": rng.random(n) < 0.05}
    return GroundTruth(scene_id=scene, track_id=np.tile(np.arange(PER_SCENE), n_scenes)[:n].astype(np.int64),
                       trajectory=trajectory, is_ood=is_ood, tags=tags)


def synthetic_submission(gt: GroundTruth, noise_m: float, rng: np.random.Generator, name: str) -> Submission:
    """The truth plus a per-mode offset of ``noise_m`` metres (doubled on shifted requests)."""
    scale = noise_m * np.where(gt.is_ood, 2.0, 1.0)[:, None, None, None]
    offsets = rng.normal(0.0, 1.0, (gt.n, MODES, 1, 2)) * scale
    uncertainty = np.linalg.norm(offsets[:, 0, 0], axis=-1) + rng.normal(0, noise_m, gt.n)
    return Submission(
        scene_id=gt.scene_id, track_id=gt.track_id, trajectories=(gt.trajectory[:, None] + offsets).astype(np.float32),
        weights=np.tile(np.array([0.6, 0.3, 0.1], np.float32), (gt.n, 1)), uncertainty=uncertainty.astype(np.float32),
        mode_mask=np.ones((gt.n, MODES), bool), metadata={"team": name, "method": f"noise {noise_m:.2f} m"},
    )


def _cpu_s() -> float:
    """CPU seconds of this process and of its finished worker processes."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--submissions", type=int, default=10)
    parser.add_argument("--requests", type=int, default=100_000)
    parser.add_argument("--resamples", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=None, help="processes (default: one per CPU)")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory(prefix="bench-leaderboard-") as tmp:
        root = Path(tmp)
        (root / "subs").mkdir()
        start = time.perf_counter()
        gt = synthetic_ground_truth(args.requests, rng)
        save_ground_truth(gt, root / "gt.npz")
        for i, noise in enumerate(np.linspace(0.2, 2.0, args.submissions)):
            save_submission(synthetic_submission(gt, float(noise), rng, f"team {i:02d}"), root / "subs" / f"s{i:02d}.npz")
        print(f"wrote {args.submissions} submissions x {args.requests:,} requests in {time.perf_counter() - start:.1f} s")
        config = LeaderboardConfig(n_resamples=args.resamples)
        for label in ("empty cache", "warm cache"):
            cpu, start = _cpu_s(), time.perf_counter()
            board = leaderboard([root / "subs"], ground_truth=root / "gt.npz", config=config, cache_dir=root / "cache",
                                workers=args.workers)
            scored = time.perf_counter()
            write_report(board, root / "report")
            done = time.perf_counter()
            print(f"{label}: leaderboard {scored - start:.1f} s + report {done - scored:.1f} s = {done - start:.1f} s "
                  f"wall, {_cpu_s() - cpu:.1f} s CPU ({args.resamples} resamples; leader {board.entries[0].name!r})")


if __name__ == "__main__":
    main()
