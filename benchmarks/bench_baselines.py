"""Speed and size of the baselines: parameters, training samples/s and inference requests/s.

CPU (default): every preset of every registered baseline, on synthetic 17 x 128 x 128 requests
(:mod:`synthetic_requests`), batches made once beforehand so that only the model is timed::

    python benchmarks/bench_baselines.py [--threads 2] [--steps 5]

GPU (``--paper-gpu-step``): a few training steps of a paper preset (bf16 autocast, AdamW) at the
largest batch that fits, starting from the paper's global batch and halving on out-of-memory; inputs
are random tensors made on the GPU, so nothing but the model and optimiser is timed::

    python benchmarks/bench_baselines.py --paper-gpu-step [--baseline vit_transformer] [--batch 1024] [--steps 10]

``--paper-gpu-step --device cpu --batch 2`` runs the same loop on the CPU, as a smoke test of the script.

Training loop (``--train-loop``): each learned CPU preset on the default benchmark's real training
requests, one step's time split by stage (data: scene decode, render or cache read, collate; model
inputs; forward and loss; backward; optimiser), for the loop as it was (rasters drawn every epoch, the
ViT patchify in the default NCHW layout) and as it is (rasters read from the lossless cache, NHWC
patchify); rounds alternate the two and the medians are printed with their ratio::

    python benchmarks/bench_baselines.py --train-loop [--threads 2] [--steps 6] [--rounds 3]
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import numpy as np
import torch

from baselines.batch import model_inputs
from baselines.losses import motion_loss
from baselines.registry import BASELINES, get_baseline
from benchmark.data.torch_dataset import collate

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the synthetic requests are a test fixture
from synthetic_requests import SyntheticRequests  # noqa: E402


def count_parameters(spec, config) -> int:
    """Parameters of all members, counted on the meta device (nothing is allocated)."""
    if not spec.trains:
        return 0
    with torch.device("meta"):
        member = spec.factory(config, 0)
    return sum(p.numel() for p in member.parameters()) * config.ensemble.size


def _batch(n: int) -> dict:
    data = SyntheticRequests(n, seed=0, ood_fraction=0.5)
    return collate([data[i] for i in range(n)])


def train_speed(spec, config, batch_size: int, steps: int, device: torch.device) -> float:
    """Training samples/s of one member: forward, loss, backward, AdamW step (2 warm-up steps untimed)."""
    model = spec.factory(config, 0).to(device).train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4)
    batch = _batch(batch_size)
    gt = batch["ground_truth"].to(device)
    inputs = model_inputs(batch, device, model.noise_shape, (0, 1))
    for i in range(steps + 2):
        if i == 2:
            start = time.perf_counter()
        out = model(*inputs)
        loss = motion_loss(out.trajectories, out.logits, out.uncertainty, gt, batch["has_ground_truth"])
        optimizer.zero_grad(set_to_none=True)
        loss.total.backward()
        optimizer.step()
    return steps * batch_size / (time.perf_counter() - start)


def predict_speed(spec, config, batch_size: int, repeats: int) -> float:
    """Inference requests/s of the whole predictor (all ensemble members, RIP) on CPU (1 warm-up call)."""
    predictor = spec.predictor(config, seed=0)
    batch = _batch(batch_size)
    predictor.predict(batch)
    start = time.perf_counter()
    for _ in range(repeats):
        predictor.predict(batch)
    return repeats * batch_size / (time.perf_counter() - start)


def cpu_report(steps: int) -> None:
    print(f"CPU, {torch.get_num_threads()} threads, torch {torch.__version__}; synthetic 17 x 128 x 128 requests")
    print(f"{'baseline':<18} {'preset':<10} {'members':>7} {'params':>13} {'train batch':>11} {'train samples/s':>15} "
          f"{'predict requests/s':>18}")
    for name in BASELINES:
        spec = get_baseline(name)
        for preset, config in spec.presets.items():
            params = count_parameters(spec, config)
            big = preset == "paper"
            if spec.trains:
                batch = 8 if big else config.train.global_batch_size  # the paper batch does not fit a CPU step
                train = f"{train_speed(spec, config, batch, 2 if big else steps, torch.device('cpu')):15.1f}"
                members = config.ensemble.size
            else:
                batch, train, members = "-", f"{'-':>15}", 1
            predict = predict_speed(spec, config, 16 if big else 256, 2 if big else 5)
            print(f"{name:<18} {preset:<10} {members:>7} {params:>13,} {batch!s:>11} {train} {predict:18.1f}")


def paper_gpu_step(baseline: str, batch: int, steps: int, compile_model: bool, device_name: str = "cuda") -> None:
    """Time training steps of a paper preset at the largest batch that fits, halving from ``batch``.

    ``device_name="cpu"`` runs the same loop on the CPU (a smoke test of this script: no bf16, no memory figures).
    """
    cuda = device_name == "cuda"
    if cuda and not torch.cuda.is_available():
        raise SystemExit("--paper-gpu-step needs a CUDA device (or --device cpu for a smoke test)")
    device = torch.device(device_name)
    spec = get_baseline(baseline)
    config = spec.config("paper")
    if cuda:
        torch.backends.cuda.matmul.allow_tf32 = True
        torch.backends.cudnn.allow_tf32 = True
    name = torch.cuda.get_device_name() if cuda else "CPU"
    params = count_parameters(spec, config) // config.ensemble.size
    print(f"{name}, torch {torch.__version__}; {baseline} paper, {params:,} parameters per member, "
          f"{'bf16 autocast' if cuda else 'float32'}, AdamW")
    model = spec.factory(config, 0).to(device).train()
    net = torch.compile(model) if compile_model else model
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=1e-2, fused=cuda)
    c = getattr(config.model, "in_channels", 17)
    size = getattr(config.model, "raster_size", 128)
    autocast = torch.autocast("cuda", dtype=torch.bfloat16) if cuda else contextlib.nullcontext()
    sync = torch.cuda.synchronize if cuda else (lambda: None)
    while batch >= 1:
        try:
            raster = (torch.rand(batch, c, size, size, device=device) > 0.9).float()  # sparse like real rasters
            kinematics = torch.randn(batch, 4, device=device) * 5
            noise = torch.randn(batch, *model.noise_shape, device=device) if model.noise_shape else None
            gt = torch.randn(batch, 25, 2, device=device).cumsum(dim=1)
            has_gt = torch.ones(batch, dtype=torch.bool, device=device)
            if cuda:
                torch.cuda.reset_peak_memory_stats()
            times = []
            for i in range(steps + 2):  # two untimed warm-up steps
                sync()
                start = time.perf_counter()
                with autocast:
                    out = net(raster, kinematics, noise)
                loss = motion_loss(out.trajectories, out.logits, out.uncertainty, gt, has_gt)
                optimizer.zero_grad(set_to_none=True)
                loss.total.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
                optimizer.step()
                sync()
                if i >= 2:
                    times.append(time.perf_counter() - start)
            median = sorted(times)[len(times) // 2]
            memory = f", peak memory {torch.cuda.max_memory_allocated() / 2**30:.1f} GiB" if cuda else ""
            print(f"batch {batch}: {batch / median:,.1f} samples/s (median step {median * 1e3:.1f} ms over {steps})"
                  f"{memory}, loss {loss.total.item():.1f}")
            return
        except torch.cuda.OutOfMemoryError:
            print(f"batch {batch}: out of memory")
            raster = kinematics = noise = gt = has_gt = out = loss = None
            optimizer.zero_grad(set_to_none=True)
            torch.cuda.empty_cache()
            batch //= 2


def _nchw_forward(self, raster: torch.Tensor) -> torch.Tensor:
    """The ViT encoder's forward as it was: the patchify convolution on the NCHW raster."""
    x = self.patch(self.stem(raster)).flatten(2).transpose(1, 2)
    x = torch.cat([self.cls.expand(x.shape[0], -1, -1), x], dim=1) + self.position
    for block in self.blocks:
        x = block(x)
    return self.ln_f(x)


def _loop_stages(model, dataset, order, batch_size: int, steps: int) -> dict[str, float]:
    """Seconds per sample of each stage of ``steps`` training steps (two untimed warm-up steps first)."""
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4)
    totals = dict.fromkeys(("data", "inputs", "forward", "backward", "optimiser"), 0.0)
    for i in range(steps + 2):
        marks = [time.perf_counter()]
        batch = collate(dataset.__getitems__(order[i * batch_size:(i + 1) * batch_size]))
        marks.append(time.perf_counter())
        inputs = model_inputs(batch, "cpu", model.noise_shape, (0, 1))
        marks.append(time.perf_counter())
        out = model(*inputs)
        loss = motion_loss(out.trajectories, out.logits, out.uncertainty, batch["ground_truth"],
                           batch["has_ground_truth"])
        marks.append(time.perf_counter())
        optimizer.zero_grad(set_to_none=True)
        loss.total.backward()
        marks.append(time.perf_counter())
        optimizer.step()
        marks.append(time.perf_counter())
        if i >= 2:
            for key, a, b in zip(totals, marks, marks[1:]):
                totals[key] += (b - a) / (steps * batch_size)
    return totals


def train_loop_report(steps: int, rounds: int) -> None:
    """The training step of each learned CPU preset by stage, as it was and as it is (see the module doc)."""
    import statistics
    import tempfile

    from baselines.run import default_data_dir, open_split
    from baselines.vit_transformer import ViTEncoder
    from benchmark.data.torch_dataset import request_order

    root = default_data_dir()
    drawn = open_split(root, "train")
    with tempfile.TemporaryDirectory() as tmp:
        sub = drawn.index.select(requests=np.isin(np.arange(drawn.index.n), _first_requests(drawn, 4096)))
        from benchmark.data.raster_cache import build_raster_cache
        from benchmark.data.torch_dataset import RequestDataset

        start = time.perf_counter()
        path = build_raster_cache(sub, drawn.raster_config, Path(tmp) / "train", workers=1)
        print(f"raster cache of {sub.n} requests: {time.perf_counter() - start:.1f} s on one process, "
              f"{sum(f.stat().st_size for f in path.iterdir()) / sub.n / 1e3:.0f} kB per request")
        datasets = {"was": RequestDataset(sub, raster_config=drawn.raster_config),
                    "is": RequestDataset(sub, raster_config=drawn.raster_config, raster_cache=path)}
        order = request_order(sub, 0).tolist()
        print(f"CPU, {torch.get_num_threads()} threads; stages in ms per sample, medians of {rounds} rounds")
        print(f"{'preset':<28} {'loop':<4} " + " ".join(f"{k:>9}" for k in ("data", "inputs", "forward",
              "backward", "optimiser")) + f" {'samples/s':>10}")
        for name in ("vit_transformer", "cnn"):
            spec = get_baseline(name)
            config = spec.config(spec.default_preset)
            batch = config.train.global_batch_size
            results: dict[str, list[dict[str, float]]] = {"was": [], "is": []}
            for r in range(rounds):
                for loop in ("was", "is") if r % 2 == 0 else ("is", "was"):
                    model = spec.factory(config, 0).train()
                    if loop == "was" and name == "vit_transformer":
                        model = model.to(memory_format=torch.contiguous_format)
                        model.encoder.forward = _nchw_forward.__get__(model.encoder, ViTEncoder)
                    results[loop].append(_loop_stages(model, datasets[loop], order, batch, steps))
            rates = {}
            for loop, runs in results.items():
                median = {k: statistics.median(run[k] for run in runs) for k in runs[0]}
                rates[loop] = 1.0 / sum(median.values())
                print(f"{name + ' ' + spec.default_preset:<28} {loop:<4} "
                      + " ".join(f"{v * 1e3:9.2f}" for v in median.values()) + f" {rates[loop]:10.1f}")
            print(f"{'':<28} is / was: {rates['is'] / rates['was']:.2f}x samples/s")


def _first_requests(dataset, n: int) -> np.ndarray:
    """The rows of the first ``n`` requests of the training order (whole scenes of seed 0's order)."""
    from benchmark.data.torch_dataset import request_order

    return np.sort(request_order(dataset.index, 0)[:n])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    parser.add_argument("--steps", type=int, default=5, help="timed training steps per preset")
    parser.add_argument("--paper-gpu-step", action="store_true", help="GPU training steps of a paper preset")
    parser.add_argument("--train-loop", action="store_true", help="the CPU presets' training step by stage, "
                        "as it was and as it is, on the default benchmark")
    parser.add_argument("--rounds", type=int, default=3, help="with --train-loop: alternating rounds")
    parser.add_argument("--baseline", default="vit_transformer", help="with --paper-gpu-step: which baseline")
    parser.add_argument("--batch", type=int, default=None, help="with --paper-gpu-step: first batch to try "
                        "(default: the preset's global batch)")
    parser.add_argument("--compile", action="store_true", help="with --paper-gpu-step: torch.compile the model")
    parser.add_argument("--device", default="cuda", choices=("cuda", "cpu"),
                        help="with --paper-gpu-step: cpu runs the same loop as a smoke test")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.train_loop:
        train_loop_report(max(args.steps, 2), args.rounds)
    elif args.paper_gpu_step:
        batch = args.batch or get_baseline(args.baseline).config("paper").train.global_batch_size
        paper_gpu_step(args.baseline, batch, max(args.steps, 3), args.compile, args.device)
    else:
        cpu_report(args.steps)


if __name__ == "__main__":
    main()
