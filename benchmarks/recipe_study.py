"""The fixed-budget recipe study of the learned CPU presets: one proxy run per candidate, scored on dev.

Every candidate (a change of one thing against its model's CPU preset, or a combination of winners)
trains on the same proxy budget, ``--samples`` training samples, and is scored on the full
development split (in-distribution and shifted) by the harness scorer: R-AUC of cNLL (the figure the
presets are chosen by), cNLL and minADE. The search is the same for both models: the same number of
candidates, the same samples, the same proxy schedule and the same data.

The proxy: ``PROXY_EPOCHS`` epochs over a seeded subset of whole training scenes holding
``samples / PROXY_EPOCHS`` requests (the same subset for every candidate), each candidate's schedule
compressed to those epochs (warm-up and the AdamW -> SGD switch at the same fractions). A budget of
samples rather than seconds keeps the study exact on a shared machine; what each candidate costs is
measured beside it (``--calibration-steps`` real training steps, data loading included, on a
throw-away copy of the model: CPU- and wall-milliseconds per sample), so that a candidate which
wins only by costing more is seen as such. Rasters come from lossless caches in the study folder
(bitwise the drawn ones), so the study spends its time on the models.

Resumable: each candidate has its folder under ``--out`` (``calibration.json``, the training loop's
``last.pt``) and its row goes to ``rows.jsonl`` when scored; running the script again skips the rows
there and resumes the rest.
``--table`` prints the Markdown table of every finished row (the one in docs/training.md)::

    python benchmarks/recipe_study.py --out runs/recipe_study [--samples 18000] [--only vit_transformer/base]
    python benchmarks/recipe_study.py --out runs/recipe_study --table
    python benchmarks/recipe_study.py --out runs/recipe_study2 --round 2 --fraction 0.25 --rasters runs/recipe_study/rasters
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import torch

from baselines.augment import AugmentConfig
from baselines.batch import model_inputs
from baselines.checkpoint import load_checkpoint
from baselines.datasets import whole_scenes
from baselines.losses import motion_loss
from baselines.registry import get_baseline
from baselines.run import default_data_dir, open_split
from baselines.train import _optimizer, evaluate_dev, train
from benchmark.data.raster_cache import build_raster_cache, cache_key
from benchmark.data.torch_dataset import RequestDataset
from benchmark.io import atomic_write_text

PROXY_EPOCHS = 3
SEED = 0
ROT = AugmentConfig(max_rotation_deg=15.0)
ROT_MIRROR = AugmentConfig(max_rotation_deg=15.0, mirror=True)

# (model, candidate, what it changes, {"model.<field>" | "train.<field>": value}); round 1 changes one
# thing against the preset, the same kinds of change for both models where both have them
CANDIDATES: list[tuple[str, str, str, dict[str, Any]]] = [
    ("vit_transformer", "base", "cpu_small as it is: patchify 16 (64 tokens), 4 x 128 encoder, 2 decoder layers, "
     "lr 5e-4, AdamW then SGD, no augmentation", {}),
    ("cnn", "base", "cpu as it is: MobileNetV2 x0.35, 5 stages, 128 features, lr 1e-3, AdamW, no augmentation", {}),
    ("vit_transformer", "aug_rot", "rotation +-15 deg", {"train.augment": ROT}),
    ("cnn", "aug_rot", "rotation +-15 deg", {"train.augment": ROT}),
    ("vit_transformer", "aug_rot_mirror", "rotation +-15 deg and mirroring", {"train.augment": ROT_MIRROR}),
    ("cnn", "aug_rot_mirror", "rotation +-15 deg and mirroring", {"train.augment": ROT_MIRROR}),
    ("vit_transformer", "lr_x2", "AdamW lr 1e-3", {"train.adamw_lr": 1e-3}),
    ("cnn", "lr_x2", "AdamW lr 2e-3", {"train.adamw_lr": 2e-3}),
    ("vit_transformer", "lr_x0.5", "AdamW lr 2.5e-4", {"train.adamw_lr": 2.5e-4}),
    ("cnn", "lr_x0.5", "AdamW lr 5e-4", {"train.adamw_lr": 5e-4}),
    ("vit_transformer", "adamw_only", "AdamW for the whole schedule (no switch to SGD)", {"train.sgd_epochs": 0}),
    ("cnn", "adamw_sgd", "AdamW then SGD for the last third (the transformer's schedule)",
     {"train.sgd_epochs": 1, "train.sgd_lr": 1e-3, "train.restart_epochs": 1}),
    ("vit_transformer", "hybrid16", "hybrid: conv stem 3 x (3x3 stride 2: 32, 64, 128 ch) + patchify 2 (64 tokens)",
     {"model.stem": (32, 64, 128)}),
    ("cnn", "width_0.5", "width multiplier 0.5", {"model.width_mult": 0.5}),
    ("vit_transformer", "patch8", "patchify 8 (256 tokens of 8 m)", {"model.patch_size": 8}),
    ("cnn", "width_0.25", "width multiplier 0.25", {"model.width_mult": 0.25}),
    ("vit_transformer", "hybrid8", "hybrid: conv stem 2 x (32, 64 ch) + patchify 2 (256 tokens)",
     {"model.stem": (32, 64), "model.patch_size": 8}),
    ("cnn", "stages_6", "6 MobileNetV2 stages (adds the 160-channel stage, stride 32)",
     {"model.stages": "stages_6"}),
    # the noise of the proxy itself: the preset again with another seed (initialisation, order, noise)
    ("vit_transformer", "base_seed1", "cpu_small as it is, seed 1", {"seed": 1}),
    ("cnn", "base_seed1", "cpu as it is, seed 1", {"seed": 1}),
    ("vit_transformer", "deep_narrow", "encoder 8 x 96 (about the step time of 4 x 128)",
     {"model.n_layer": 8, "model.n_embd": 96}),
    ("cnn", "features_256", "256 features (GRU state)", {"model.feature_dim": 256}),
    ("vit_transformer", "shallow_wide", "encoder 2 x 192 (about the step time of 4 x 128)",
     {"model.n_layer": 2, "model.n_embd": 192, "model.n_head": 4}),
    ("cnn", "head_512", "head convolution 512 channels", {"model.head_channels": 512}),
    ("vit_transformer", "dec_4", "4 decoder layers", {"model.dec_layer": 4}),
    ("cnn", "no_kinematics", "without the velocity/acceleration input", {"model.use_kinematics": False}),
    ("vit_transformer", "dec_1", "1 decoder layer", {"model.dec_layer": 1}),
    ("cnn", "features_64", "64 features (GRU state)", {"model.feature_dim": 64}),
    # the learning rate beyond the best point of the first pass
    ("vit_transformer", "lr_x4", "AdamW lr 2e-3", {"train.adamw_lr": 2e-3}),
    ("cnn", "lr_x4", "AdamW lr 4e-3", {"train.adamw_lr": 4e-3}),
]

# round 2: the leading changes of round 1 confirmed on a proxy of 3 epochs over a quarter of the
# training split (2.2x the samples of round 1), the preset again beside them; the same count for both
# models, each probing past its best learning rate and combining it with the next best change
ROUND2: list[tuple[str, str, str, dict[str, Any]]] = [
    ("vit_transformer", "base", "cpu_small as it is", {}),
    ("cnn", "base", "cpu as it is", {}),
    ("vit_transformer", "lr_x2", "AdamW lr 1e-3", {"train.adamw_lr": 1e-3}),
    ("cnn", "lr_x4", "AdamW lr 4e-3", {"train.adamw_lr": 4e-3}),
    ("vit_transformer", "lr_x3", "AdamW lr 1.5e-3", {"train.adamw_lr": 1.5e-3}),
    ("cnn", "lr_x8", "AdamW lr 8e-3", {"train.adamw_lr": 8e-3}),
    ("vit_transformer", "lr_x2_adamw_only", "AdamW lr 1e-3, no switch to SGD",
     {"train.adamw_lr": 1e-3, "train.sgd_epochs": 0}),
    ("cnn", "lr_x4_features_256", "AdamW lr 4e-3, 256 features", {"train.adamw_lr": 4e-3, "model.feature_dim": 256}),
    ("vit_transformer", "lr_x2_aug_rot_mirror", "AdamW lr 1e-3, rotation +-15 deg and mirroring",
     {"train.adamw_lr": 1e-3, "train.augment": ROT_MIRROR}),
    ("cnn", "lr_x4_aug_rot_mirror", "AdamW lr 4e-3, rotation +-15 deg and mirroring",
     {"train.adamw_lr": 4e-3, "train.augment": ROT_MIRROR}),
    # a change of the decoder (not the seed's architecture): a learned query per mode slot, so that the
    # modes need not be told apart by their noise alone; against the CNN's next best head change
    ("vit_transformer", "lr_x2_mode_queries", "AdamW lr 1e-3, a learned query per mode slot (DETR-like decoder)",
     {"train.adamw_lr": 1e-3, "model.mode_queries": True}),
    ("cnn", "lr_x4_head_512", "AdamW lr 4e-3, head convolution 512 channels",
     {"train.adamw_lr": 4e-3, "model.head_channels": 512}),
]

# round 3, on round 2's proxy: each model's best learning rate with every change that beat its
# learning-rate-only row of round 2 (all winners together), the same with another seed, and two more
# points each: the ViT's winners without some of the changes, the CNN's learning rate either side of its best
VIT_WINNERS = {"train.adamw_lr": 1.5e-3, "train.sgd_epochs": 0, "train.augment": ROT_MIRROR, "model.mode_queries": True}
CNN_WINNERS = {"train.adamw_lr": 4e-3}  # no change of round 2 beat lr x4 alone
ROUND3: list[tuple[str, str, str, dict[str, Any]]] = [
    ("vit_transformer", "winners", "AdamW lr 1.5e-3 throughout (no SGD), rotation and mirroring, mode queries",
     VIT_WINNERS),
    ("cnn", "winners", "AdamW lr 4e-3 (the only change of round 2 that won)", CNN_WINNERS),
    ("vit_transformer", "winners_seed1", "the same, seed 1", {**VIT_WINNERS, "seed": 1}),
    ("cnn", "winners_seed1", "the same, seed 1", {**CNN_WINNERS, "seed": 1}),
    ("vit_transformer", "lr_x3_adamw_only", "AdamW lr 1.5e-3 throughout (no SGD)",
     {"train.adamw_lr": 1.5e-3, "train.sgd_epochs": 0}),
    ("cnn", "lr_x6", "AdamW lr 6e-3", {"train.adamw_lr": 6e-3}),
    # the winners without the one change of architecture (the seed's decoder kept), against one more
    # point of the CNN's learning rate below its best
    ("vit_transformer", "winners_no_queries", "the winners without mode queries (the seed's architecture)",
     {k: v for k, v in VIT_WINNERS.items() if k != "model.mode_queries"}),
    ("cnn", "lr_x3", "AdamW lr 3e-3", {"train.adamw_lr": 3e-3}),
]

# the chosen recipes (the presets' new settings): per model the round-3 row of least dev R-AUC cNLL, the
# simpler one where two are within that model's seed spread there (the winners rows against their seed 1)
VIT_CHOSEN = {"train.adamw_lr": 1.5e-3, "train.sgd_epochs": 0}
CNN_CHOSEN = {"train.adamw_lr": 4e-3}

# how each chosen recipe grows with data: the same 3 epochs over 1/2 and all of the training split (the
# same seeded scene order, so each subset holds the smaller ones); the 1/4 point is round 3's row
SCALING: list[tuple[str, str, str, dict[str, Any]]] = [
    ("vit_transformer", "chosen_half", "the chosen recipe on 1/2 of the train split", {**VIT_CHOSEN, "data.fraction": 0.5}),
    ("cnn", "chosen_half", "the chosen recipe on 1/2 of the train split", {**CNN_CHOSEN, "data.fraction": 0.5}),
    ("vit_transformer", "chosen_all", "the chosen recipe on all of the train split", {**VIT_CHOSEN, "data.fraction": 1.0}),
    ("cnn", "chosen_all", "the chosen recipe on all of the train split", {**CNN_CHOSEN, "data.fraction": 1.0}),
]

# round 4, on round 2's proxy: the transformer's uncertainty is its erratic part (R-AUC / cNLL of 0.21-0.58
# across rows, the CNN's 0.17-0.28): its U head reads the decoded mode tokens, which carry each request's
# noise, where the CNN's reads the encoder's features. U read from the latent, with and without learned mode
# queries (both not the seed's decoder), against the chosen recipe's seed spread; the CNN's chosen recipe
# with two more seeds and augmentation again, so that both selections rest on as many rows
ROUND4: list[tuple[str, str, str, dict[str, Any]]] = [
    ("vit_transformer", "chosen_u_latent", "the chosen recipe, U read from the latent (not the seed's decoder)",
     {**VIT_CHOSEN, "model.uncertainty_from": "latent"}),
    ("cnn", "chosen_seed2", "the chosen recipe, seed 2", {**CNN_CHOSEN, "seed": 2}),
    ("vit_transformer", "chosen_u_latent_queries", "the chosen recipe, U from the latent, mode queries",
     {**VIT_CHOSEN, "model.uncertainty_from": "latent", "model.mode_queries": True}),
    ("cnn", "chosen_aug_rot_mirror_seed1", "the chosen recipe, rotation and mirroring, seed 1",
     {**CNN_CHOSEN, "train.augment": ROT_MIRROR, "seed": 1}),
    ("vit_transformer", "chosen_seed1", "the chosen recipe, seed 1", {**VIT_CHOSEN, "seed": 1}),
    ("cnn", "chosen_seed3", "the chosen recipe, seed 3", {**CNN_CHOSEN, "seed": 3}),
]

ROUNDS = {"1": CANDIDATES, "2": ROUND2, "3": ROUND3, "scaling": SCALING, "4": ROUND4}


# the CPU presets' schedules as they were when the study ran (every candidate is a change against these);
# the presets now hold the chosen recipes at the full budget
STUDY_BASE: dict[str, dict[str, Any]] = {
    "vit_transformer": {"adamw_epochs": 4, "sgd_epochs": 2, "adamw_lr": 5e-4, "warmup_epochs": 0.5},
    "cnn": {"adamw_epochs": 4, "sgd_epochs": 0, "adamw_lr": 1e-3, "warmup_epochs": 0.5},
}


def candidate_config(model: str, changes: dict[str, Any]) -> Any:
    """The study's base (the model's CPU preset, its schedule as in ``STUDY_BASE``) with ``changes`` applied
    and its schedule compressed to the proxy epochs."""
    spec = get_baseline(model)
    config = spec.config(spec.default_preset)
    config = dataclasses.replace(config, train=dataclasses.replace(config.train, **STUDY_BASE[model]))
    rooms: dict[str, dict[str, Any]] = {"model": {}, "train": {}}
    for key, value in changes.items():
        if key in ("seed", "data.fraction"):
            continue
        room, name = key.split(".")
        if value == "stages_6":
            from baselines.cnn import MOBILENET_V2_STAGES

            value = MOBILENET_V2_STAGES[:6]
        rooms[room][name] = value
    train_cfg = dataclasses.replace(config.train, **rooms["train"])
    return dataclasses.replace(config, model=dataclasses.replace(config.model, **rooms["model"]),
                               train=proxy_schedule(config.train, train_cfg))


def proxy_schedule(preset: Any, train_cfg: Any) -> Any:
    """``train_cfg`` over ``PROXY_EPOCHS`` epochs: the SGD share of its schedule kept (rounded, at least one
    AdamW epoch), the warm-up the same fraction of the AdamW phase as in the preset."""
    total = train_cfg.adamw_epochs + train_cfg.sgd_epochs
    sgd = min(PROXY_EPOCHS - 1, round(PROXY_EPOCHS * train_cfg.sgd_epochs / total)) if train_cfg.sgd_epochs else 0
    if train_cfg.sgd_epochs and train_cfg.sgd_epochs != preset.sgd_epochs:
        sgd = train_cfg.sgd_epochs  # a candidate that sets the SGD phase sets it in proxy epochs
    adamw = PROXY_EPOCHS - sgd
    warmup = preset.warmup_epochs / max(1, preset.adamw_epochs) * adamw
    return dataclasses.replace(train_cfg, adamw_epochs=adamw, sgd_epochs=sgd, warmup_epochs=warmup,
                               restart_epochs=min(train_cfg.restart_epochs, max(1, sgd)))


def calibrate(spec: Any, config: Any, train_set: Any, steps: int) -> dict[str, float]:
    """CPU- and wall-seconds per training sample of the real loop (loader, augmentation, step) on a copy."""
    from baselines.augment import augment_batch
    from torch.utils.data import DataLoader
    from benchmark.data.torch_dataset import collate

    model = spec.factory(config, SEED).train()
    optimizer = _optimizer("adamw", model, config.train)
    loader = iter(DataLoader(train_set, batch_size=config.train.global_batch_size, shuffle=False,
                             collate_fn=collate, num_workers=0))
    for i in range(steps + 2):
        if i == 2:
            cpu, wall = time.process_time(), time.perf_counter()
        batch = next(loader)
        if config.train.augment.enabled:
            batch = augment_batch(batch, config.train.augment, (SEED, 1))
        out = model(*model_inputs(batch, "cpu", model.noise_shape, (SEED, 1)))
        loss = motion_loss(out.trajectories, out.logits, out.uncertainty, batch["ground_truth"],
                           batch["has_ground_truth"], config.train.uncertainty_weight)
        optimizer.zero_grad(set_to_none=True)
        loss.total.backward()
        optimizer.step()
    n = steps * config.train.global_batch_size
    return {"cpu_s_per_sample": (time.process_time() - cpu) / n, "wall_s_per_sample": (time.perf_counter() - wall) / n,
            "parameters": sum(p.numel() for p in model.parameters())}


def cached_subset(train_set: RequestDataset, requests: int, cache: Path) -> RequestDataset:
    """Whole scenes of the training split in a fixed seeded order, until ``requests`` requests are in,
    with their rasters from a lossless cache under ``cache``."""
    sub = whole_scenes(train_set.index, requests, seed=12345)
    path = build_raster_cache(sub, train_set.raster_config, cache / f"train-{cache_key(sub, train_set.raster_config)[:16]}")
    return RequestDataset(sub, raster_config=train_set.raster_config, raster_cache=path)


def run_candidate(entry: tuple, out: Path, splits: dict[str, Any], steps: int) -> dict[str, Any]:
    """Calibrate, train and score one candidate in ``out`` (resuming what an earlier run left)."""
    model_name, name, what, changes = entry
    seed = changes.get("seed", SEED)
    spec = get_baseline(model_name)
    config = candidate_config(model_name, changes)
    out.mkdir(parents=True, exist_ok=True)
    calibration_path = out / "calibration.json"
    if calibration_path.exists():
        calibration = json.loads(calibration_path.read_text())
    else:
        calibration = calibrate(spec, config, splits["subset"], steps)
        atomic_write_text(calibration_path, json.dumps(calibration, indent=1))
    subset = splits["subset"]
    if "data.fraction" in changes:  # a larger (or smaller) share of the same seeded scene order
        subset = cached_subset(splits["train"], round(changes["data.fraction"] * len(splits["train"])),
                               splits["rasters"])
    model = spec.factory(config, seed)
    cpu = time.process_time()
    result = train(model, config.train, subset, None, out_dir=out, seed=seed, num_workers=1,
                   run_info={"study": name, "baseline": model_name})
    train_cpu = time.process_time() - cpu  # the main process only (the loader worker's CPU is not in it)
    model.load_state_dict(load_checkpoint(result.last_path, "cpu")["model"])
    start = time.perf_counter()
    dev = evaluate_dev(model, splits["dev"], seed, 256, torch.device("cpu"), num_workers=1)
    row = {"model": model_name, "candidate": name, "what": what, "seed": seed, "parameters": calibration["parameters"],
           "cpu_s_per_sample": calibration["cpu_s_per_sample"], "wall_s_per_sample": calibration["wall_s_per_sample"],
           "train_requests": len(subset), "train_samples": len(subset) * PROXY_EPOCHS,
           "train_seconds": result.train_seconds, "train_main_cpu_s": train_cpu if result.resumed_epochs == 0 else None,
           "dev_seconds": time.perf_counter() - start, "final_loss": result.history[-1].loss,
           "config": {"model": dataclasses.asdict(config.model), "train": dataclasses.asdict(config.train)}, **dev}
    return row


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown: one row per candidate, grouped by model, in run order; the best R-AUC of each model bold."""
    lines = ["| model | candidate | what | params | CPU / wall ms per sample | dev R-AUC cNLL | dev cNLL | dev minADE | "
             "dev cNLL in / shifted |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for model in ("vit_transformer", "cnn"):
        mine = [r for r in rows if r["model"] == model]
        best = min((r["r_auc_cnll_all"] for r in mine), default=math.nan)
        for r in mine:
            score = f"{r['r_auc_cnll_all']:.2f}"
            lines.append(f"| {model} | {r['candidate']} | {r['what']} | {r['parameters'] / 1e6:.2f} M | "
                         f"{r['cpu_s_per_sample'] * 1e3:.1f} / {r['wall_s_per_sample'] * 1e3:.1f} | "
                         f"{'**' + score + '**' if r['r_auc_cnll_all'] == best else score} | {r['cnll_all']:.1f} | "
                         f"{r['min_ade_all']:.3f} | {r['cnll_in']:.1f} / {r['cnll_shifted']:.1f} |")
    return "\n".join(lines)


# the rows of each chosen recipe on growing shares of the train split: round 3's quarter, the scaling rows
SCALING_POINTS = {"vit_transformer": ("lr_x3_adamw_only", "chosen_half", "chosen_all"),
                  "cnn": ("winners", "chosen_half", "chosen_all")}


def scaling_figure(rows: list[dict[str, Any]], path: Path) -> None:
    """Dev R-AUC cNLL and cNLL against training requests, both models in one figure (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
    for model, names in SCALING_POINTS.items():
        found = [next(r for r in rows if r["model"] == model and r["candidate"] == n and r.get("seed", 0) == SEED)
                 for n in names if any(r["model"] == model and r["candidate"] == n for r in rows)]
        x = [r["train_requests"] for r in found]
        for ax, key in zip(axes, ("r_auc_cnll_all", "cnll_all")):
            ax.plot(x, [r[key] for r in found], marker="o", label=model)
    for ax, label in zip(axes, ("dev R-AUC cNLL", "dev cNLL")):
        ax.set_xscale("log")
        ax.set_xlabel("training requests (3 epochs)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("runs/recipe_study"), help="the study's folder")
    parser.add_argument("--samples", type=int, default=18000, help="training samples per candidate")
    parser.add_argument("--fraction", type=float, default=None,
                        help="instead of --samples: the share of the training split's requests per proxy epoch")
    parser.add_argument("--round", choices=sorted(ROUNDS), default="1", help="which list of candidates")
    parser.add_argument("--rasters", type=Path, default=None,
                        help="the folder of raster caches (default OUT/rasters; rounds can share one)")
    parser.add_argument("--calibration-steps", type=int, default=10, help="timed steps of the calibration")
    parser.add_argument("--only", action="append", default=[], help="MODEL/CANDIDATE to run (repeatable)")
    parser.add_argument("--table", action="store_true", help="print the table of the finished rows and stop")
    parser.add_argument("--figure", type=Path, default=None,
                        help="write the data-scaling figure of the chosen recipes (PNG) and stop")
    args = parser.parse_args()
    rows_path = args.out / "rows.jsonl"
    rows = [json.loads(line) for line in rows_path.read_text().splitlines()] if rows_path.exists() else []
    if args.figure is not None:
        scaling_figure(rows, args.figure)
        return
    if args.table:  # the rows of --round (round 1's folder holds only round 1)
        names = {(m, c) for m, c, _, _ in ROUNDS[args.round]}
        print(table([r for r in rows if (r["model"], r["candidate"]) in names]))
        return
    done = {(r["model"], r["candidate"]) for r in rows}
    root = default_data_dir()
    rasters = args.rasters or args.out / "rasters"
    splits = {"train": open_split(root, "train"), "dev": open_split(root, "dev", raster_cache=rasters)}
    requests = args.samples // PROXY_EPOCHS
    if args.fraction is not None:
        requests = round(args.fraction * len(splits["train"]))
    splits["subset"] = cached_subset(splits["train"], requests, rasters)
    splits["rasters"] = rasters
    print(f"{len(splits['subset'])} training requests x {PROXY_EPOCHS} epochs per candidate", flush=True)
    torch.set_num_threads(2)
    for entry in ROUNDS[args.round]:
        key = f"{entry[0]}/{entry[1]}"
        if (entry[0], entry[1]) in done or (args.only and key not in args.only):
            continue
        print(f"{time.strftime('%H:%M:%S')} {key}: {entry[2]}", flush=True)
        row = run_candidate(entry, args.out / entry[0] / entry[1], splits, args.calibration_steps)
        rows.append(row)
        atomic_write_text(rows_path, "".join(json.dumps(r) + "\n" for r in rows))
        print(f"{time.strftime('%H:%M:%S')} {key}: dev R-AUC cNLL {row['r_auc_cnll_all']:.2f}, cNLL {row['cnll_all']:.1f}, "
              f"minADE {row['min_ade_all']:.3f}; {row['train_requests']} requests x {PROXY_EPOCHS}, "
              f"{row['train_seconds']:.0f} s training, {row['dev_seconds']:.0f} s dev", flush=True)


if __name__ == "__main__":
    sys.exit(main())
