"""What the loader tests compare batches with: the same requests drawn item by item in the test process."""

from __future__ import annotations

import torch

from benchmark.data import RasterConfig
from benchmark.data.torch_dataset import collate

SMALL = RasterConfig(height_px=32, width_px=32, resolution_m=2.0)  # rasters small enough for many batches


def per_item_batch(dataset, indices):
    """The batch of requests ``indices`` from ``dataset[i]`` one at a time, stacked by ``collate``."""
    return collate([dataset[i] for i in indices])


def assert_same_batch(got, expected):
    """Same keys in the same order, tensors of the same dtype, shape and values, the same lists."""
    assert list(got) == list(expected)
    for key, value in expected.items():
        if isinstance(value, torch.Tensor):
            assert got[key].dtype == value.dtype and got[key].shape == value.shape, key
            assert torch.equal(got[key], value), key
        else:
            assert got[key] == value, key
