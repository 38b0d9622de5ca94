"""Batch memory against torch's own DataLoader paths, in the real training loop.

    python benchmarks/bench_loader.py                         # default benchmark, cnn cpu, 40 steps
    python benchmarks/bench_loader.py --baseline vit_transformer --preset cpu_small
    python benchmarks/bench_loader.py --data DIR --steps 100 --workers 0 1 2 --repeats 3

Run from the repository root with it on the path (``PYTHONPATH=.``) to measure this checkout.

Three ways for the training loader to hand a batch to the training step, the same requests, model
and seed in each (the weights after the epoch are the same, which the script checks):

* ``blocks``: :class:`~benchmark.data.torch_dataset.RequestDataset` as it is: in a worker the items are
  drawn into reused blocks (:mod:`benchmark.data.batch_memory`, memory files mapped once by the
  worker); in the main process into fresh memory, so without workers it is the ``fresh`` path.
* ``fresh``: the same drawing into the batch arrays, in fresh memory per batch: in a worker torch
  shared memory, allocated as ``default_collate`` allocates it, and sent the usual way.
* ``items``: the textbook path: ``__getitem__`` per request, and the collate function stacks them
  (``default_collate`` into shared memory in a worker).

Each configuration trains one epoch of ``--steps`` steps through :func:`baselines.train.train` (the real
loop: sampler, collate, augmentation, model inputs, optimiser, checkpoint) and then iterates the same
loader alone. Prints figures only; nothing is asserted. Other processes share the CPUs: compare the
CPU-seconds as well as the wall times, and repeat the run.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import os
import resource
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import get_worker_info

from baselines.distributed import context
from baselines.registry import get_baseline
from baselines.train import _loader, train
from benchmark.data.items import batch_specs
from benchmark.data.render import RasterConfig
from benchmark.data.splits import open_split
from benchmark.data.torch_dataset import RequestBatch, RequestDataset

MODES = ("blocks", "fresh", "items")


class _FreshArrays:
    """The batch arrays of one batch in memory of its own: torch shared memory in a loader worker (the
    storage ``default_collate`` makes there), ordinary memory otherwise. Duck-types ``BatchArrays``."""

    def __init__(self, specs, shared: bool) -> None:
        self.tensors: dict[str, torch.Tensor] = {}
        for key, shape, dtype in specs:
            elem = torch.from_numpy(np.empty(0, dtype))
            if shared:
                storage = elem._typed_storage()._new_shared(int(np.prod(shape)), device=elem.device)
                self.tensors[key] = elem.new(storage).resize_(*shape)
            else:
                self.tensors[key] = torch.empty(shape, dtype=elem.dtype)
        self.arrays = {key: t.numpy() for key, t in self.tensors.items()}

    def batch(self, extra: dict[str, Any], order, in_block) -> dict[str, Any]:
        values = {**self.tensors, **extra}
        return {key: values[key] for key in order}


class FreshDataset(RequestDataset):
    """:class:`RequestDataset` drawing each batch into fresh memory instead of a reused block."""

    def __getitems__(self, indices: list[int]) -> RequestBatch:
        for i in indices:
            self._check(i)
        fresh = _FreshArrays(batch_specs(len(indices), self.raster_config), shared=get_worker_info() is not None)
        ids = [self._reader.fill(int(i), fresh.arrays, b, self._cached_raster(int(i))) for b, i in enumerate(indices)]
        return RequestBatch(fresh, ids)


class ItemsDataset(RequestDataset):
    """:class:`RequestDataset` without ``__getitems__``: the DataLoader asks for one item at a time."""

    __getitems__ = None  # type: ignore[assignment]


_CLASSES = {"blocks": RequestDataset, "fresh": FreshDataset, "items": ItemsDataset}


def _usage() -> tuple[float, int]:
    """(CPU seconds, minor page faults) of this process and its finished children."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime, own.ru_minflt + kids.ru_minflt


def _train_once(mode: str, index, spec, config, workers: int, seed: int, tmp: Path) -> dict[str, float]:
    dataset = _CLASSES[mode](index, raster_config=RasterConfig() if spec.needs_raster else None)
    model = spec.factory(config, seed)
    (cpu0, faults0), t0 = _usage(), time.perf_counter()
    with tempfile.TemporaryDirectory(dir=tmp) as out:
        result = train(model, config.train, dataset, out_dir=out, seed=seed, num_workers=workers)
    gc.collect()
    t1 = time.perf_counter()
    cpu1, faults1 = _usage()
    record = result.history[-1]
    checksum = float(sum(p.detach().double().sum() for p in model.parameters()))
    samples = record.samples_per_s * record.seconds
    # the loader alone, same arguments as the training loop's
    _, loader = _loader(dataset, config.train, context("cpu"), seed, workers)
    (cpu2, faults2), t2, touched = _usage(), time.perf_counter(), 0.0
    for batch in loader:
        touched += float(batch["raster"].reshape(-1)[::1024].sum()) if "raster" in batch else 0.0
    del batch, loader
    gc.collect()
    t3 = time.perf_counter()
    cpu3, faults3 = _usage()
    return {"train_wall": t1 - t0, "epoch_s": record.seconds, "train_cpu": cpu1 - cpu0,
            "train_faults": (faults1 - faults0) / samples, "samples": samples, "loss": record.loss,
            "checksum": checksum, "load_wall": t3 - t2, "load_cpu": cpu3 - cpu2,
            "load_faults": (faults3 - faults2) / samples}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, help="dataset folder (default: the embedded default benchmark)")
    parser.add_argument("--split", default="train")
    parser.add_argument("--baseline", default="cnn")
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--steps", type=int, default=40, help="training steps per configuration")
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 1], help="loader worker counts to try")
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    parser.add_argument("--repeats", type=int, default=2, help="rounds over all configurations (interleaved)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    if args.data is None:
        from baselines.run import default_data_dir
        args.data = default_data_dir()
    spec = get_baseline(args.baseline)
    config = spec.config(args.preset)
    batch = config.train.global_batch_size
    config = dataclasses.replace(config, train=config.train.with_epochs(1))
    full = open_split(args.data, args.split)
    counts = np.bincount(full.request_scene, minlength=full.num_scenes)
    scenes = int(np.searchsorted(np.cumsum(counts), args.steps * batch)) + 1
    index = full.select(np.arange(full.num_scenes) < scenes)
    print(f"{os.cpu_count()} CPUs, torch {torch.__version__} with {torch.get_num_threads()} threads, load average "
          f"{os.getloadavg()[0]:.1f} at start")
    print(f"{args.baseline} {args.preset}, batch {batch}: {index.n} requests of {scenes} scenes of {args.data} "
          f"{args.split} = {index.n // batch} steps")
    rows: dict[tuple[str, int], list[dict[str, float]]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-loader-") as tmp:
        # untimed: the first epoch of a process also pays for thread pools, imports and the page cache
        _train_once(args.modes[0], index, spec, config, args.workers[0], args.seed, Path(tmp))
        for r in range(args.repeats):
            for workers in args.workers if r % 2 == 0 else args.workers[::-1]:
                for mode in args.modes[r % len(args.modes):] + args.modes[:r % len(args.modes)]:  # rotated
                    row = _train_once(mode, index, spec, config, workers, args.seed, Path(tmp))
                    rows.setdefault((mode, workers), []).append(row)
                    print(f"  round {r + 1}, {mode:6s} {workers} workers: epoch {row['epoch_s']:.1f} s "
                          f"({row['samples'] / row['epoch_s']:.1f} samples/s), {row['train_cpu']:.1f} CPU-s; loader "
                          f"alone {row['samples'] / row['load_wall']:.0f} req/s, {row['samples'] / row['load_cpu']:.0f}"
                          f" req/CPU-s; loss {row['loss']:.6f}", flush=True)
    print("\nmedians over rounds (training epoch wall s, samples/s, CPU-s per sample; loader alone: requests per "
          "CPU-second, page faults per request):")
    for workers in args.workers:
        base = None
        for mode in args.modes:
            runs = rows[(mode, workers)]
            med = {k: float(np.median([row[k] for row in runs])) for k in runs[0]}
            rate, load_rate = med["samples"] / med["epoch_s"], med["samples"] / med["load_cpu"]
            base = base or (rate, load_rate)
            same = len({row["checksum"] for row in runs}) == 1
            print(f"  {workers} workers {mode:6s}: epoch {med['epoch_s']:6.1f} s  {rate:6.1f} samples/s "
                  f"(x{rate / base[0]:.3f})  {1e3 * med['train_cpu'] / med['samples']:.1f} CPU-ms/sample | loader "
                  f"{load_rate:5.0f} req/CPU-s (x{load_rate / base[1]:.2f}), {med['load_faults']:.0f} faults/req"
                  f"{'' if same else '  (weights differ between rounds!)'}")
    checks = {round(runs[0]["checksum"], 6) for runs in rows.values()}
    print(f"weights after the epoch {'identical in every configuration' if len(checks) == 1 else 'DIFFER: ' + str(checks)}")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
