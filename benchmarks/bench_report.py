"""Wall time of ``bench report`` on the committed reference entries, with an empty and with a filled cache.

    python benchmarks/bench_report.py [--repeat 3] [--tree DIR] [--ground-truth gt.npz]

Runs ``python -m benchmark report submissions/`` as a user does (against the embedded default
benchmark's evaluation split, generated on first use), in a child process with the source tree
``--tree`` (default: this checkout) first on its path, so two checkouts can be compared on one
machine. Each repeat scores into a fresh cache (the cold run) and then reads it (the warm run). Prints
the figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_report(tree: Path, ground_truth: Path, folder: Path) -> float:
    """Seconds of one ``bench report`` of ``submissions/`` with the cache ``folder/cache``."""
    env = {**os.environ, "PYTHONPATH": str(tree), "COLUMNS": "100"}
    command = [sys.executable, "-m", "benchmark", "report", str(ROOT / "submissions"), "--ground-truth",
               str(ground_truth), "--out", str(folder / "report"), "--cache-dir", str(folder / "cache")]
    start = time.perf_counter()
    done = subprocess.run(command, env=env, cwd=folder, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr}")
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--tree", type=Path, default=ROOT, help="the source tree to time (default: this one)")
    parser.add_argument("--ground-truth", type=Path, help="default: the embedded benchmark's evaluation split")
    args = parser.parse_args()
    if args.ground_truth is None:
        from benchmark.world.default import default_ground_truth

        args.ground_truth = default_ground_truth("default", "eval")
    cold, warm = [], []
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            cold.append(run_report(args.tree, args.ground_truth, Path(tmp)))
            warm.append(run_report(args.tree, args.ground_truth, Path(tmp)))
    for name, times in (("empty cache", cold), ("filled cache", warm)):
        print(f"{args.tree}: bench report, {name}: median {statistics.median(times):.2f} s "
              f"(runs: {', '.join(f'{t:.2f}' for t in times)})")


if __name__ == "__main__":
    main()
