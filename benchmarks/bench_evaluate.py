"""Wall time and peak memory of ``bench evaluate`` end to end, and of loading a ``.pb`` submission.

Makes a synthetic submission of 500,000 requests (K = 5, about 40,000 scenes) and its ground truth
(with is_ood) as ``.npz`` in a temporary folder, then runs, each as a fresh process:

1. ``python -m benchmark evaluate SUB.npz --ground-truth GT.npz --json OUT.json`` (start-up, load,
   validate, score, scene-bootstrap intervals, write JSON);
2. loading the same submission converted to ``.pb`` (``load_submission``), and, for comparison,
   writing it.

Prints the figures; targets for step 1 are 20 s and 4 GiB. Run from the repository root::

    PYTHONPATH=. python benchmarks/bench_evaluate.py [--requests 500000] [--modes 5] [--scenes 40000]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

GIB = 2**30


def measured(command: list[str]) -> tuple[float, float, str]:
    """Run ``command``; returns (wall seconds, peak resident memory in GiB, stderr)."""
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - start
    stderr = process.stderr.read()
    process.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{stderr}")
    return wall, usage.ru_maxrss * 1024 / GIB, stderr  # ru_maxrss is in KiB on Linux


def make_files(folder: Path, n: int, k: int, n_scenes: int) -> tuple[Path, Path]:
    """Write the synthetic submission and ground truth as .npz, generated in slices to bound memory.

    Runs in a child process (``--make``): a child's peak RSS as the kernel reports it includes what
    its parent held when it forked, so the measuring process must stay small.
    """
    from benchmark.formats.synthetic import synthetic_arrays

    step = 50_000
    subs, gts = [], []
    for a in range(0, n, step):
        size = min(step, n - a)
        first, last = a * n_scenes // n, (a + size) * n_scenes // n
        sub, gt = synthetic_arrays(size, k, n_scenes=max(1, last - first), seed=a, first_scene=first)
        subs.append(sub)
        gts.append(gt)
    sub = {name: np.concatenate([s[name] for s in subs]) for name in subs[0]}
    gt = {name: np.concatenate([g[name] for g in gts]) for name in gts[0]}
    np.savez(folder / "sub.npz", **sub)
    np.savez(folder / "gt.npz", **gt)
    print(f"made {n} requests, K = {k}, {len(np.unique(gt['scene_id']))} scenes, {gt['is_ood'].mean():.0%} shifted")
    return folder / "sub.npz", folder / "gt.npz"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=500_000)
    parser.add_argument("--modes", type=int, default=5)
    parser.add_argument("--scenes", type=int, default=40_000)
    parser.add_argument("--make", type=Path, help=argparse.SUPPRESS)  # internal: write the files there
    args = parser.parse_args()
    if args.make:
        make_files(args.make, args.requests, args.modes, args.scenes)
        return
    python = sys.executable
    with tempfile.TemporaryDirectory(prefix="bench_evaluate_") as tmp:
        folder = Path(tmp)
        sizes = ["--requests", str(args.requests), "--modes", str(args.modes), "--scenes", str(args.scenes)]
        subprocess.run([python, __file__, *sizes, "--make", str(folder)], check=True)
        sub, gt = folder / "sub.npz", folder / "gt.npz"
        mb = (sub.stat().st_size + gt.stat().st_size) / 2**20
        print(f"submission + ground truth npz: {mb:.0f} MiB")

        wall, peak, _ = measured([python, "-m", "benchmark", "--help"])
        print(f"bench --help (start-up):            {wall:6.2f} s  peak {peak:5.2f} GiB")
        out = folder / "result.json"
        wall, peak, err = measured([python, "-m", "benchmark", "evaluate", str(sub), "--ground-truth", str(gt), "--json", str(out)])
        print(f"bench evaluate (end to end):        {wall:6.2f} s  peak {peak:5.2f} GiB  (targets 20 s, 4 GiB)")
        if err.strip():
            print(f"  stderr: {err.strip()}")

        pb = folder / "sub.pb"
        code = f"from benchmark.formats import convert; convert({str(sub)!r}, {str(pb)!r})"
        wall, peak, _ = measured([python, "-c", code])
        print(f"convert npz -> pb (load + write):   {wall:6.2f} s  peak {peak:5.2f} GiB  ({pb.stat().st_size / 2**20:.0f} MiB)")
        code = f"from benchmark.formats import load_submission; load_submission({str(pb)!r})"
        wall, peak, _ = measured([python, "-c", code])
        print(f"load_submission(.pb):               {wall:6.2f} s  peak {peak:5.2f} GiB")
        code = f"from benchmark.formats import load_submission; load_submission({str(sub)!r})"
        wall, peak, _ = measured([python, "-c", code])
        print(f"load_submission(.npz):              {wall:6.2f} s  peak {peak:5.2f} GiB")


if __name__ == "__main__":
    main()
