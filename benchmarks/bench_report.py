"""Wall time of ``bench report`` on the committed reference entries, with an empty and with a filled cache.

    python benchmarks/bench_report.py [--repeat 3] [--tree DIR ...] [--ground-truth gt.npz]

Runs ``python -m benchmark report submissions/`` as a user does (against the embedded default
benchmark's evaluation split, generated on first use), in a child process with a source tree
(``--tree``, default this checkout) first on its path. With several trees, each repeat runs every tree
in turn, so that two checkouts are compared under the same load on one machine. Each run scores into a
fresh cache (the cold run) and then reads it (the warm run). Prints the figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_report(tree: Path, ground_truth: Path, folder: Path) -> tuple[float, float]:
    """Wall and CPU (user + system, the command's processes) seconds of one ``bench report`` of
    ``submissions/`` with the cache ``folder/cache``."""
    env = {**os.environ, "PYTHONPATH": str(tree), "COLUMNS": "100"}
    command = [sys.executable, "-m", "benchmark", "report", str(ROOT / "submissions"), "--ground-truth",
               str(ground_truth), "--out", str(folder / "report"), "--cache-dir", str(folder / "cache")]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, env=env, cwd=folder, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--tree", type=Path, action="append", help="a source tree to time (default: this one); "
                        "repeatable")
    parser.add_argument("--ground-truth", type=Path, help="default: the embedded benchmark's evaluation split")
    args = parser.parse_args()
    if args.ground_truth is None:
        from benchmark.world.default import default_ground_truth

        args.ground_truth = default_ground_truth("default", "eval")
    trees = args.tree or [ROOT]
    times: dict[tuple[Path, str], list[tuple[float, float]]] = {
        (t, kind): [] for t in trees for kind in ("empty", "filled")}
    for _ in range(args.repeat):
        for tree in trees:
            with tempfile.TemporaryDirectory() as tmp:
                times[tree, "empty"].append(run_report(tree, args.ground_truth, Path(tmp)))
                times[tree, "filled"].append(run_report(tree, args.ground_truth, Path(tmp)))
    for (tree, kind), runs in times.items():
        wall, cpu = zip(*runs)
        print(f"{tree}: bench report, {kind} cache: wall median {statistics.median(wall):.2f} s, best "
              f"{min(wall):.2f} s; CPU median {statistics.median(cpu):.2f} s, best {min(cpu):.2f} s "
              f"(wall of each run: {', '.join(f'{t:.2f}' for t in wall)})")


if __name__ == "__main__":
    main()
