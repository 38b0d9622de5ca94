"""Training from the lossless raster cache is training from drawn rasters: the same batches, the same weights."""

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from baselines.augment import augment_batch
from baselines.registry import get_baseline
from baselines.run import open_split
from baselines.train import train
from benchmark.data.raster_cache import build_raster_cache
from benchmark.data.torch_dataset import RequestDataset, collate


@pytest.fixture(scope="module")
def pair(tiny_root, tmp_path_factory):
    """The first scenes of the tiny benchmark's train split, drawn and from the cache."""
    drawn_full = open_split(tiny_root, "train")
    index = drawn_full.index
    keep = np.zeros(index.num_scenes, bool)
    keep[: min(6, index.num_scenes)] = True
    sub = index.select(scenes=keep)
    config = drawn_full.raster_config
    path = build_raster_cache(sub, config, tmp_path_factory.mktemp("cache") / "train", workers=2)
    return RequestDataset(sub, raster_config=config), RequestDataset(sub, raster_config=config, raster_cache=path)


def test_augmented_training_batches_are_bitwise_the_drawn_ones(pair):
    drawn, cached = pair
    augment = get_baseline("vit_transformer").config("tiny").train.augment
    assert augment.enabled and augment.mirror
    for workers in (0, 1):
        loaders = [DataLoader(ds, batch_size=8, collate_fn=collate, num_workers=workers) for ds in (drawn, cached)]
        for a, b in zip(*loaders):
            a, b = augment_batch(a, augment, (0, 1)), augment_batch(b, augment, (0, 1))
            assert a["scene_id"] == b["scene_id"] and a["track_id"] == b["track_id"]
            for key in ("raster", "ground_truth", "history", "velocity", "acceleration"):
                assert torch.equal(a[key], b[key]), key


def test_a_training_epoch_from_the_cache_gives_the_same_weights(pair, tmp_path):
    drawn, cached = pair
    spec = get_baseline("vit_transformer")
    config = spec.config("tiny")
    models = []
    for name, data in (("drawn", drawn), ("cached", cached)):
        model = spec.factory(config, 0)
        train(model, config.train, data, None, out_dir=tmp_path / name, seed=0)
        models.append(model)
    torch.testing.assert_close(models[0].state_dict(), models[1].state_dict(), rtol=0, atol=0)


def test_open_split_builds_the_cache_once_and_reuses_it(tiny_root, tmp_path):
    first = open_split(tiny_root, "dev", raster_cache=tmp_path)
    (folder,) = tmp_path.iterdir()
    assert folder.name.startswith("dev-") and first.raster_cache == folder
    stamp = (folder / "key.json").stat().st_mtime_ns
    again = open_split(tiny_root, "dev", raster_cache=tmp_path)
    assert again.raster_cache == folder and (folder / "key.json").stat().st_mtime_ns == stamp
    assert torch.equal(again[0]["raster"], open_split(tiny_root, "dev")[0]["raster"])
