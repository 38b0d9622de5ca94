"""Wall time and peak memory of ``bench evaluate`` end to end, and of loading a ``.pb`` submission.

Makes a synthetic submission of 500,000 requests (K = 5, about 40,000 scenes) and its ground truth
(with is_ood) as ``.npz`` in a temporary folder, the ground truth also as ``.pb``, then runs, each as a
fresh process:

1. ``python -m benchmark evaluate SUB.npz --ground-truth GT.pb --json OUT.json`` (start-up, load,
   validate, score, scene-bootstrap intervals of the three subsets, write JSON), and the same with
   ``--resamples 0`` (no intervals) as the reference run: the ratio of the two is the price of the
   intervals;
2. loading the same submission converted to ``.pb`` (``load_submission``), and, for comparison,
   writing it.

Prints the figures; targets for step 1 are 10 s (with intervals) and 4 GiB. Run from the repository
root::

    PYTHONPATH=. python benchmarks/bench_evaluate.py [--requests 500000] [--modes 5] [--scenes 40000] [--workers 1]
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


def measured(command: list[str]) -> tuple[float, float, float, str]:
    """Run ``command``; returns (wall seconds, CPU seconds, peak resident memory in GiB, stderr).

    CPU time (user + system) is printed too: on a shared machine it moves less with the load than
    wall time does.
    """
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - start
    stderr = process.stderr.read()
    process.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{stderr}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss * 1024 / GIB, stderr  # maxrss: KiB on Linux


def make_files(folder: Path, n: int, k: int, n_scenes: int) -> tuple[Path, Path]:
    """Write the synthetic submission and ground truth as .npz, generated in slices to bound memory.

    Runs in a child process (``--make``): a child's peak RSS as the kernel reports it includes what
    its parent held when it forked, so the measuring process must stay small.
    """
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the synthetic arrays are a test fixture
    from synthetic_submissions import synthetic_arrays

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
    parser.add_argument("--workers", type=int, default=1, help="bench evaluate --workers")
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

        print(f"load average before: {' '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} CPUs")
        out, pb, gt_pb = folder / "result.json", folder / "sub.pb", folder / "gt.pb"
        subprocess.run(_call(f"convert({str(gt)!r}, {str(gt_pb)!r})"), check=True)
        evaluate = [python, "-m", "benchmark", "evaluate", str(sub), "--ground-truth", str(gt_pb), "--json", str(out),
                    "--workers", str(args.workers)]
        steps = [
            ("bench --help (start-up)", [python, "-m", "benchmark", "--help"]),
            ("bench evaluate --resamples 0", [*evaluate, "--resamples", "0"]),
            ("bench evaluate (end to end)", evaluate),
            ("convert npz -> pb (load + write)", _call(f"convert({str(sub)!r}, {str(pb)!r})")),
            ("load_submission(.pb)", _call(f"load_submission({str(pb)!r})")),
            ("load_submission(.npz)", _call(f"load_submission({str(sub)!r})")),
        ]
        walls = {}
        for label, command in steps:
            wall, cpu, peak, err = measured(command)
            walls[label] = wall, cpu
            print(f"{label:34s} wall {wall:6.2f} s  cpu {cpu:6.2f} s  peak {peak:5.2f} GiB")
            if label == "bench evaluate (end to end)":
                (w0, c0), (w1, c1) = walls["bench evaluate --resamples 0"], walls[label]
                print(f"{'':34s} with / without intervals: wall {w1 / w0:.2f}x, cpu {c1 / c0:.2f}x; "
                      f"intervals {w1 - w0:.2f} s of wall")
                print(f"{'':34s} (targets: 10 s, 4 GiB){'  stderr: ' + err.strip() if err.strip() else ''}")
        print(f"pb file: {pb.stat().st_size / 2**20:.0f} MiB")
        print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")


def _call(statement: str) -> list[str]:
    return [sys.executable, "-c", f"from benchmark.formats import convert, load_submission; {statement}"]


if __name__ == "__main__":
    main()
