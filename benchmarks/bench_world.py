"""Generation speed of the simulated benchmark: prints scenes/s per core and per wall second.

    python benchmarks/bench_world.py --preset small --workers 2
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from benchmark.world.generate import generate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--preset", default="small")
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        root = generate(args.preset, Path(tmp) / "bench", workers=args.workers)
        wall = time.perf_counter() - started
        m = json.loads((root / "manifest.json").read_text())
    scenes = sum(s["scenes"] for s in m["splits"].values())
    requests = sum(s["requests"] for s in m["splits"].values())
    t = m["timings"]
    print(f"preset {args.preset}: {scenes} scenes, {requests} requests in {wall:.1f} s wall on {t['workers']} workers")
    print(f"simulation {t['simulate_s']} s, cutting {t['cut_s']} s (summed over runs)")
    print(f"{t['scenes_per_core_s']} scenes/s per core, {scenes / wall:.1f} scenes/s wall")


if __name__ == "__main__":
    main()
