"""Reading at scale: the index of a split and a training epoch's loader, measured on a folder you have
and scaled to the ``large`` preset (or any number of requests), with the CPU cores a GPU needs.

    python benchmarks/bench_reading.py ~/.cache/shifts-bench/default-v2 --split train
    python benchmarks/bench_reading.py DIR --requests 1306000 --batches 20 --gpu-samples-per-s 3000

Run from the repository root with it on the path (``PYTHONPATH=.``). Prints figures only.

Nothing is written into DIR: its shard folders are reached through symbolic links from a temporary
root (with a copy of the tags file's lines), so that the index cache goes there; ``--shards K``
measures on the first K shards (1,000 scenes each).

- Index: the first build (every scene parsed and checked) in one process, its CPU-seconds per 1,000
  requests, the listing and fingerprint that every open repeats (one ``stat`` per scene file), and the
  cache's size and load time; each scaled linearly to ``--requests``.
- Loader: the training loop's own loader (``baselines.train.RankSampler`` over the seeded epoch order,
  scenes kept together, 17 x 128 x 128 rasters drawn on the fly), ``--batches`` batches of
  ``--batch-size`` after one untimed batch: with 0 workers the CPU-seconds per request are the cost
  of one core; with ``--workers`` loader workers, the requests/s of the pipeline. Cores per GPU =
  the GPU's training samples/s divided by the requests per core-second; the GPU figure is an input.
"""

from __future__ import annotations

import argparse
import gc
import os
import resource
import tempfile
import time
from pathlib import Path

from benchmark.data import RasterConfig, open_split
from benchmark.data.folders import list_scene_files
from benchmark.data.index import cache_path, fingerprint, load_folder_index


def _cpu_s() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _linked_root(source: Path, folder: str, tmp: Path, shards: int | None) -> Path:
    """A root in ``tmp`` whose scene folder links to the first ``shards`` shard folders of ``source``
    (all when None), with the matching lines of the tags file."""
    pb, tags = source / f"{folder}_pb", source / f"{folder}_tags.txt"
    if not pb.is_dir() or not tags.is_file():
        raise SystemExit(f"{source} has no {pb.name}/ and {tags.name}")
    root = tmp / "linked"
    (root / pb.name).mkdir(parents=True)
    names = sorted(e.name for e in os.scandir(pb) if e.is_dir())[:shards]
    count = 0
    for name in names:
        (root / pb.name / name).symlink_to((pb / name).resolve())
        count += sum(1 for e in os.scandir(pb / name) if e.name.endswith(".pb"))
    lines = tags.read_text(encoding="utf-8").splitlines(keepends=True)[:count]
    (root / tags.name).write_text("".join(lines), encoding="utf-8")
    return root


def bench_index(root: Path, folder: str, target: int, workers: int) -> None:
    cpu0, t0 = _cpu_s(), time.perf_counter()
    index = load_folder_index(root, folder, workers=workers)  # built, and cached in the linked root
    build_wall, build_cpu = time.perf_counter() - t0, _cpu_s() - cpu0
    n, scenes = index.track_id.shape[0], index.files.shape[0]
    scale = target / n
    t0 = time.perf_counter()
    files = list_scene_files(root, folder)
    fingerprint(root, folder, files)
    listing = time.perf_counter() - t0
    size = cache_path(root, folder).stat().st_size
    t0 = time.perf_counter()
    load_folder_index(root, folder, workers=workers)
    cached = time.perf_counter() - t0
    print(f"index of {folder}: {scenes} scenes, {n} requests ({n / scenes:.2f} per scene); scaled x{scale:.1f} to "
          f"{target:,} requests ({scenes * scale:,.0f} scenes)")
    print(f"  first build, {workers} process(es): {build_wall:.1f} s wall, {build_cpu:.1f} CPU-seconds = "
          f"{1e3 * build_cpu / n:.2f} CPU-seconds per 1,000 requests -> {build_cpu * scale / 60:.1f} CPU-minutes at "
          f"scale ({build_cpu * scale / 60 / 16:.1f} min on 16 cores)")
    print(f"  listing + fingerprint (every open): {listing:.2f} s -> {listing * scale:.1f} s at scale")
    print(f"  cache: {size / 2**20:.1f} MiB, opened in {cached:.2f} s (listing included) -> "
          f"{size * scale / 2**20:.0f} MiB, {cached * scale:.1f} s at scale")


def _loader_pass(ds, batch_size: int, workers: int, batches: int) -> tuple[int, float, float]:
    """(requests, wall s, CPU s) of ``batches`` batches after one untimed batch, workers shut down."""
    from torch.utils.data import DataLoader

    from baselines.train import RankSampler
    from benchmark.data.torch_dataset import collate

    loader = DataLoader(ds, batch_size=batch_size, sampler=RankSampler(ds, seed=0), drop_last=True,
                        collate_fn=collate, num_workers=workers)
    it = iter(loader)
    next(it)
    cpu0, t0, count = _cpu_s(), time.perf_counter(), 0
    for _ in range(batches):
        count += len(next(it)["track_id"])
    wall = time.perf_counter() - t0
    del it, loader
    gc.collect()  # ends the workers, so that their CPU time is counted
    return count, wall, _cpu_s() - cpu0


def bench_loader(root: Path, split: str, batch_size: int, batches: int, workers: int, target: int,
                 gpu_rate: float | None) -> None:
    from benchmark.data.torch_dataset import RequestDataset

    ds = RequestDataset(open_split(root, split, workers=1), raster_config=RasterConfig())
    count, wall, cpu = _loader_pass(ds, batch_size, 0, batches)
    per_core = count / cpu
    print(f"loader (the training loop's, 17x128x128 on the fly), batch {batch_size}, {batches} batches:")
    print(f"  0 workers: {count} requests in {wall:.1f} s wall, {cpu:.1f} CPU-seconds = {per_core:.0f} requests per "
          f"core-second")
    if workers:
        count_w, wall_w, cpu_w = _loader_pass(ds, batch_size, workers, batches)
        print(f"  {workers} worker(s): {count_w / wall_w:.0f} requests/s wall; {cpu_w:.1f} CPU-seconds "
              f"(prefetched batches included) = {count_w / cpu_w:.0f} requests per CPU-second")
    print(f"  an epoch of {target:,} requests: {target / per_core / 3600:.1f} core-hours of loading "
          f"({target / per_core / 16 / 60:.0f} min on 16 loader cores)")
    if gpu_rate:
        print(f"  a GPU training {gpu_rate:,.0f} samples/s needs {gpu_rate / per_core:.1f} loader cores (INPUT: "
              "the GPU rate given)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("root", type=Path, help="a dataset folder (read only)")
    parser.add_argument("--split", default="train", help="folder to index and load (default: train)")
    parser.add_argument("--requests", type=int, default=1_306_000,
                        help="requests to scale to (default: the large preset's train, projected)")
    parser.add_argument("--workers", type=int, default=1, help="loader workers for the pipeline figure")
    parser.add_argument("--index-workers", type=int, default=1, help="processes for the index build")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--batches", type=int, default=20)
    parser.add_argument("--gpu-samples-per-s", type=float, default=None,
                        help="a GPU's training samples/s, for the cores-per-GPU figure")
    parser.add_argument("--shards", type=int, default=None, help="measure on the first SHARDS shard folders only")
    parser.add_argument("--skip-index", action="store_true")
    args = parser.parse_args()
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start")
    with tempfile.TemporaryDirectory() as tmp:
        root = _linked_root(args.root.expanduser(), args.split, Path(tmp), args.shards)
        if not args.skip_index:
            bench_index(root, args.split, args.requests, args.index_workers)
        bench_loader(root, args.split, args.batch_size, args.batches, args.workers, args.requests,
                     args.gpu_samples_per_s)
    print(f"load average {os.getloadavg()[0]:.1f} at the end (other processes share the CPUs: compare CPU-seconds)")


if __name__ == "__main__":
    main()
