"""Speed of the data layer: scene parsing, rendering + request extraction, index building.

    python benchmarks/bench_data.py                      # synthetic scenes in a temporary folder
    python benchmarks/bench_data.py DIR --split dev      # a dataset folder you have
    python benchmarks/bench_data.py --index-scenes 5000  # a smaller index-build test

Run from the repository root with it on the path (``PYTHONPATH=.``) to measure this checkout.

Prints figures only; nothing is asserted. Synthetic scenes have the sizes of real Shifts scenes
(see ``synthetic_scenes``).
"""

from __future__ import annotations

import argparse
import gc
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmark.data import RasterConfig, load_folder_index, open_split, scene_to_arrays, write_dataset_split
from benchmark.data.index import cache_path
from benchmark.data.scene_io import parse_scene

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the synthetic scenes are a test fixture
from synthetic_scenes import random_scene  # noqa: E402


def _scenes(n: int, seed: int, prefix: str, distinct: int | None = None):
    """``n`` scenes; with ``distinct``, that many random scenes repeated under new ids (fast to make)."""
    rng = np.random.default_rng(seed)
    templates = [random_scene(rng, "") for _ in range(min(n, distinct or n))]
    for i in range(n):
        scene = templates[i % len(templates)]
        scene.id = f"{prefix}{i:07d}"
        yield scene


def bench_parsing(index, limit: int) -> None:
    blobs = [index.scene_path(s).read_bytes() for s in range(min(limit, index.num_scenes))]
    t0 = time.perf_counter()
    scenes = [parse_scene(b) for b in blobs]
    t1 = time.perf_counter()
    for s in scenes:
        scene_to_arrays(s)
    t2 = time.perf_counter()
    n = len(blobs)
    print(f"scene parsing: {n} scenes, mean {np.mean([len(b) for b in blobs]) / 1e3:.0f} KB: "
          f"protobuf parse {1e3 * (t1 - t0) / n:.2f} ms/scene, conversion to arrays {1e3 * (t2 - t1) / n:.2f} ms/scene")


def _usage() -> tuple[float, float, int]:
    """(CPU seconds, of which kernel, minor page faults) of this process and its finished children."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return (own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime, own.ru_stime + kids.ru_stime,
            own.ru_minflt + kids.ru_minflt)


def _cpu_s() -> float:
    return _usage()[0]


def _load(ds, batch_size: int, num_workers: int, epochs: int) -> tuple[int, float, float, float, int]:
    """(requests, wall s, CPU s, kernel s, page faults) of ``epochs`` passes of one loader, its start and
    shutdown included."""
    from benchmark.data.torch_dataset import make_loader

    (cpu0, sys0, faults0), t0 = _usage(), time.perf_counter()
    loader = make_loader(ds, batch_size, num_workers=num_workers)
    count, touched = 0, 0.0
    for _ in range(epochs):
        for batch in loader:
            count += len(batch["track_id"])
            # read one value per 4 KiB page, as a consumer of the batch would read them all: counts the
            # page faults of mapping the batch in this process without the cost of a full pass
            touched += float(batch["raster"].reshape(-1)[::1024].sum())
        del batch
    del loader
    gc.collect()  # shuts the workers down, so that their CPU time is counted
    t1 = time.perf_counter()
    cpu, sys_s, faults = (b - a for a, b in zip((cpu0, sys0, faults0), _usage()))
    return count, t1 - t0, cpu, sys_s, faults


def bench_loading(index, batch_size: int, workers: int) -> None:
    from benchmark.data.torch_dataset import RequestDataset

    ds = RequestDataset(index, raster_config=RasterConfig())
    rates, per_cpu = {}, {}
    for num_workers in (0, workers):
        one = _load(ds, batch_size, num_workers, 1)
        three = _load(ds, batch_size, num_workers, 3)
        # epochs 2 and 3 alone (workers running, memory in place): the difference of the two runs
        later = [b - a for a, b in zip(one, three)]
        for name, (count, wall, cpu, sys_s, faults) in (("first epoch", one), ("later epochs (3-epoch run less 1-epoch run; noise can read below 0)", later)):
            print(f"render + extraction (17x128x128), {num_workers} loader workers, batch {batch_size}, {name}: "
                  f"{count} requests in {wall:.2f} s = {count / wall:.0f} requests/s wall; {count / cpu:.0f} requests "
                  f"per CPU-second ({100 * sys_s / cpu:.0f}% in the kernel, {faults / count:.0f} page faults per "
                  "request)")
        rates[num_workers], per_cpu[num_workers] = later[0] / later[1], later[0] / later[2]
    print(f"  {workers} workers vs single process, later epochs: x{rates[workers] / rates[0]:.2f} (wall)")
    cores = min(workers, os.cpu_count() or 1)
    print(f"  at the CPU cost of the {workers}-worker later epochs, {cores} cores free of other work would give about "
          f"{cores * per_cpu[workers]:.0f} requests/s (target >= 1000)")


def bench_index(root: Path, n: int, workers: int | None) -> None:
    t0 = time.perf_counter()
    write_dataset_split(root, "train", _scenes(n, 1, "i", distinct=50))
    t1 = time.perf_counter()
    print(f"index: wrote {n} scene files in {t1 - t0:.1f} s")
    cache_path(root, "train").unlink(missing_ok=True)
    cpu0, t0 = _cpu_s(), time.perf_counter()
    index = load_folder_index(root, "train", workers=workers)
    t1, cpu1 = time.perf_counter(), _cpu_s()
    again = load_folder_index(root, "train", workers=workers)
    t2 = time.perf_counter()
    assert again.track_id.shape == index.track_id.shape
    print(f"index build of {n} scenes ({index.track_id.shape[0]} valid requests), {workers or 'all'} workers: "
          f"first time {t1 - t0:.1f} s (target < 60 s; {cpu1 - cpu0:.1f} CPU-seconds), "
          f"from cache {t2 - t1:.2f} s (target < 2 s)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", nargs="?", type=Path, help="a dataset folder (default: synthetic scenes)")
    parser.add_argument("--split", default="development", help="split of ROOT to load (default: development)")
    parser.add_argument("--scenes", type=int, default=200, help="synthetic scenes for the loading figures")
    parser.add_argument("--index-scenes", type=int, default=50_000, help="scenes for the index build (0: skip)")
    parser.add_argument("--workers", type=int, default=2, help="loader / indexing workers")
    parser.add_argument("--batch-size", type=int, default=32)
    args = parser.parse_args()

    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start")
    tmp = Path(tempfile.mkdtemp(prefix="bench-data-"))
    try:
        root = args.root
        if root is None:
            root = tmp / "loading"
            write_dataset_split(root, "development", _scenes(args.scenes, 0, "s"))
        index = open_split(root, args.split, skip_invalid=True, workers=args.workers)
        print(f"{root} {args.split}: {index.num_scenes} scenes, {index.n} requests "
              f"({index.n / max(index.num_scenes, 1):.1f} per scene)")
        bench_parsing(index, 200)
        bench_loading(index, args.batch_size, args.workers)
        if args.index_scenes:
            bench_index(tmp / "index", args.index_scenes, args.workers)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"load average {os.getloadavg()[0]:.1f} at the end (other processes share the CPUs: compare CPU-seconds)")


if __name__ == "__main__":
    main()
