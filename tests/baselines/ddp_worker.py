"""One rank of the DDP test: ``torchrun --standalone --nproc_per_node 2 ddp_worker.py OUT_DIR [STOP_AFTER]``.

Trains the tiny ViT-transformer on a synthetic split through the same ``init_distributed`` + ``train``
path as ``bench train-baseline`` under torchrun; rank 0 writes OUT_DIR/last.pt. With STOP_AFTER, every
rank stops after that many epochs (as a lost machine would), leaving a checkpoint to resume.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import torch

sys.path[:0] = [str(Path(__file__).parent), str(Path(__file__).parents[1])]  # its helpers and tests/
from baseline_helpers import small, split  # noqa: E402


def job():
    """The model, config and data shared by the distributed run and its single-process reference."""
    from baselines.registry import get_baseline

    spec = get_baseline("vit_transformer")
    config = small(spec.config("tiny"))
    # 1 AdamW + 1 SGD epoch of 4 steps each; global batch 16 = 2 ranks x 8
    config = dataclasses.replace(config, train=dataclasses.replace(config.train, global_batch_size=16))
    return spec, config, split(64, "ddp")


class Stop(Exception):
    """Raised after the epoch a run is told to stop at."""


def main(out_dir: str, stop_after: int | None = None) -> None:
    from baselines.distributed import init_distributed, shutdown_distributed
    from baselines.train import train

    def stop(record):
        if stop_after is not None and record.epoch >= stop_after:
            raise Stop

    torch.set_num_threads(1)
    ctx = init_distributed("cpu")
    spec, config, data = job()
    try:
        train(spec.factory(config, 0), config.train, data, out_dir=out_dir, seed=0, device=ctx.device, on_epoch_end=stop)
    except Stop:
        pass
    shutdown_distributed()


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else None)
