"""The GPU path in one command: train, checkpoint, resume, predict and score each learned paper preset.

On a GPU machine (``--device cuda``, the default): for ``cnn`` and ``vit_transformer`` at their
``paper`` presets, on one GPU and then under ``torchrun`` on every GPU present, it trains two short
epochs on the default benchmark's training split with the real loader (``--steps`` optimiser steps
in all, at the preset's global batch, over a seeded subset of whole scenes), stopping after the
first epoch as a lost machine would and resuming for the second; it checks that the loss fell and
that the run resumed, predicts the evaluation split, scores it, and prints samples/s per GPU, the
share of the step time spent waiting for the loader, peak GPU memory and the projected epoch time
on the ``large`` preset (25 times the default's training runs)::

    python benchmarks/gpu_check.py [--steps 40] [--data DIR]

``--device cpu`` runs the same path on the ``tiny`` presets and the tiny benchmark (the multi-process
part with 2 gloo ranks), less CUDA: the test suite runs it so that the path stays working::

    python benchmarks/gpu_check.py --device cpu [--data TINY_DIR]

Exit status 0 when every check passed, 1 otherwise (each failure is printed).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

LARGE_RUNS_FACTOR = 25  # docs/world.md: `large` is `default` with 25 times the runs


class Stop(Exception):
    """Raised after the first epoch: the run stops there and is resumed."""


def job(baseline: str, device: str, steps: int, data: Path):
    """The config (two epochs of ``steps / 2`` steps) and the training subset of one check."""
    from baselines.datasets import whole_scenes
    from baselines.registry import get_baseline
    from baselines.run import open_split
    from benchmark.data.torch_dataset import RequestDataset

    spec = get_baseline(baseline)
    config = spec.config("paper" if device == "cuda" else "tiny")
    train = dataclasses.replace(config.train, adamw_epochs=1, sgd_epochs=1, warmup_epochs=0.5, restart_epochs=1,
                                dev_requests=512)
    config = dataclasses.replace(config, train=train, ensemble=dataclasses.replace(config.ensemble, size=1))
    full = open_split(data, "train")
    per_epoch = max(1, steps // 2) * train.global_batch_size
    subset = whole_scenes(full.index, per_epoch, seed=0)
    return spec, config, RequestDataset(subset, raster_config=full.raster_config), full.index.n


def run_check(baseline: str, device: str, steps: int, data: Path, out: Path) -> dict:
    """Train epoch 1, stop, resume epoch 2, predict and score eval on rank 0; the figures as a dict."""
    from baselines.distributed import init_distributed, shutdown_distributed
    from baselines.predict import ModelPredictor, predict_dataset, score_split, summary_metrics
    from baselines.run import open_split
    from baselines.train import train

    ctx = init_distributed(device)
    spec, config, subset, n_train = job(baseline, device, steps, data)
    dev = open_split(data, "dev")
    if device == "cuda":
        torch.cuda.reset_peak_memory_stats()

    def stop(record):
        if record.epoch == 1:
            raise Stop

    try:
        train(spec.factory(config, 0), config.train, subset, dev, out_dir=out, seed=0, device=ctx.device, on_epoch_end=stop)
    except Stop:
        pass
    model = spec.factory(config, 0)
    result = train(model, config.train, subset, dev, out_dir=out, seed=0, device=ctx.device)
    figures = {"baseline": baseline, "world": ctx.world_size, "resumed_epochs": result.resumed_epochs,
               "losses": [r.loss for r in result.history], "samples_per_s_per_rank":
               result.history[-1].samples_per_s / ctx.world_size,
               "loader_wait_share": result.history[-1].loader_wait_s / result.history[-1].seconds,
               "peak_gib": torch.cuda.max_memory_allocated() / 2**30 if device == "cuda" else None,
               "large_epoch_hours": LARGE_RUNS_FACTOR * n_train / result.history[-1].samples_per_s / 3600}
    if shutdown_distributed() == 0:
        start = time.perf_counter()
        split = predict_dataset(ModelPredictor([model], seed=0, device=ctx.device), open_split(data, "eval"),
                                batch_size=256, num_workers=min(4, os.cpu_count() or 1))
        figures["eval"] = summary_metrics(score_split(split))
        figures["predict_requests_per_s"] = split.submission.n / (time.perf_counter() - start)
        (out / "figures.json").write_text(json.dumps(figures))
    return figures


def verdict(figures: dict) -> list[str]:
    """What failed in one check's figures (empty when all passed)."""
    problems = []
    if figures["resumed_epochs"] != 1:
        problems.append(f"resumed {figures['resumed_epochs']} epochs, expected 1")
    if not figures["losses"][-1] < figures["losses"][0]:
        problems.append(f"loss did not fall: {figures['losses']}")
    if not all(np.isfinite(v) for v in figures.get("eval", {}).values()) or "r_auc_cnll_all" not in figures.get("eval", {}):
        problems.append(f"eval scores missing or not finite: {figures.get('eval')}")
    return problems


def show(figures: dict, device: str) -> None:
    memory = f", peak {figures['peak_gib']:.1f} GiB" if figures["peak_gib"] is not None else ""
    unit = "GPU" if device == "cuda" else "rank"
    print(f"{figures['baseline']:<16} x{figures['world']}: {figures['samples_per_s_per_rank']:,.0f} samples/s per {unit}, "
          f"loader wait {figures['loader_wait_share']:.0%}{memory}, loss {figures['losses'][0]:.1f} -> "
          f"{figures['losses'][-1]:.1f}, eval R-AUC cNLL {figures['eval']['r_auc_cnll_all']:.1f}, predict "
          f"{figures['predict_requests_per_s']:,.0f} requests/s"
          + (f"; a `large` epoch ~{figures['large_epoch_hours']:.1f} h" if device == "cuda" else ""), flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cuda", choices=("cuda", "cpu"))
    parser.add_argument("--steps", type=int, default=None, help="optimiser steps per check (default 40 on cuda, 4 on cpu)")
    parser.add_argument("--data", type=Path, default=None, help="dataset folder (default: the embedded benchmark)")
    parser.add_argument("--baseline", action="append", default=None, help="cnn and/or vit_transformer (default both)")
    parser.add_argument("--worker", type=Path, default=None, help=argparse.SUPPRESS)  # one torchrun rank
    args = parser.parse_args()
    steps = args.steps or (40 if args.device == "cuda" else 4)
    baselines = args.baseline or ["cnn", "vit_transformer"]
    if args.data is None:
        from benchmark.world.generate import ensure_benchmark

        args.data = Path(ensure_benchmark("default" if args.device == "cuda" else "tiny"))
    if args.worker is not None:
        run_check(baselines[0], args.device, steps, args.data, args.worker)
        return 0
    from baselines.distributed import check_device

    check_device(args.device)
    ranks = torch.cuda.device_count() if args.device == "cuda" else 2
    failures = []
    with tempfile.TemporaryDirectory() as tmp:
        for baseline in baselines:
            figures = run_check(baseline, args.device, steps, args.data, Path(tmp) / baseline / "one")
            show(figures, args.device)
            failures += [f"{baseline} x1: {p}" for p in verdict(figures)]
            if ranks > 1:
                folder = Path(tmp) / baseline / "all"
                command = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", str(ranks),
                           __file__, "--device", args.device, "--steps", str(steps), "--data", str(args.data),
                           "--baseline", baseline, "--worker", str(folder)]
                env = {**os.environ, "OMP_NUM_THREADS": "1"} if args.device == "cpu" else None
                done = subprocess.run(command, env=env, capture_output=True, text=True)
                if done.returncode != 0:
                    failures.append(f"{baseline} x{ranks}: torchrun exited {done.returncode}: {done.stderr[-2000:]}")
                    continue
                figures = json.loads((folder / "figures.json").read_text())
                show(figures, args.device)
                failures += [f"{baseline} x{ranks}: {p}" for p in verdict(figures)]
    for failure in failures:
        print(f"FAILED {failure}")
    print("gpu check: all passed" if not failures else f"gpu check: {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
