"""Loader workers' reusable batch memory under stress: a worker killed, a loader dropped mid-epoch, two
loaders at once over one dataset, batches kept past their blocks. Every batch that arrives must hold
exactly the values of the same requests drawn in this process, and stay so while it is kept."""

import os
import signal

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from benchmark.data import write_dataset_split
from benchmark.data.batch_memory import BLOCKS_SUPPORTED, BatchBlocks
from synthetic_scenes import random_scene
from benchmark.data.torch_dataset import RequestDataset, collate, make_loader
from data_batches import SMALL, assert_same_batch, per_item_batch

pytestmark = pytest.mark.skipif(not BLOCKS_SUPPORTED, reason="batch blocks need memfd and fcntl")

@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    rng = np.random.default_rng(11)
    write_dataset_split(root, "development", [random_scene(rng, f"s{i}", n_vehicles=5, n_lanes=6) for i in range(8)])
    return RequestDataset(root, "development", SMALL)


def _batches_of(loader):
    return [list(b) for b in loader.batch_sampler]


def _copy(batch):
    return {k: v.clone() if isinstance(v, torch.Tensor) else list(v) for k, v in batch.items()}


def test_batches_stay_right_when_a_worker_is_killed(dataset):
    loader = make_loader(dataset, 3, shuffle=True, seed=1, num_workers=2)
    expected = [per_item_batch(dataset, b) for b in _batches_of(loader)]
    it = iter(loader)
    kept = [next(it) for _ in range(3)]
    snapshots = [_copy(b) for b in kept]
    with pytest.raises(RuntimeError, match="DataLoader worker"):
        worker = it._workers[0]
        os.kill(worker.pid, signal.SIGKILL)
        # torch's SIGCHLD handler raises the error in whatever runs when the signal lands: wait for the
        # death here so that it lands inside this block (in the join or the loop), never in pytest itself
        worker.join(timeout=60)
        for _ in it:
            pass
    del it
    for batch, snapshot, want in zip(kept, snapshots, expected):
        assert_same_batch(batch, want)  # what arrived before the kill is still right
        assert_same_batch(batch, snapshot)
    fresh = make_loader(dataset, 3, shuffle=True, seed=1, num_workers=2)
    for got, want in zip(fresh, expected):
        assert_same_batch(got, want)


@pytest.mark.parametrize("persistent", [True, False])
def test_a_loader_dropped_mid_epoch_leaves_every_later_batch_right(dataset, persistent):
    loader = DataLoader(dataset, batch_size=2, num_workers=2, collate_fn=collate, persistent_workers=persistent)
    expected = [per_item_batch(dataset, b) for b in _batches_of(loader)]
    kept = None
    for _ in range(3):
        for k, batch in enumerate(loader):  # dropped after three batches, with batches in flight
            if kept is None:
                kept = batch
            if k == 2:
                break
        del batch
    assert_same_batch(kept, expected[0])
    for _ in range(2):  # whole epochs afterwards: the blocks left busy by the dropped batches are skipped
        got = list(loader)
        assert len(got) == len(expected)
        for a, b in zip(got, expected):
            assert_same_batch(a, b)
    assert_same_batch(kept, expected[0])


def test_two_loaders_at_once_over_one_dataset(dataset):
    a = make_loader(dataset, 2, shuffle=True, seed=5, num_workers=2)
    b = make_loader(dataset, 3, shuffle=True, seed=6, num_workers=1)
    want_a = [per_item_batch(dataset, i) for i in _batches_of(a)]
    want_b = [per_item_batch(dataset, i) for i in _batches_of(b)]
    for _ in range(2):
        got_a, got_b = [], []
        for x, y in zip(a, b):  # the two loaders' batches interleaved, all kept
            got_a.append(x)
            got_b.append(y)
        n = min(len(want_a), len(want_b))
        assert len(got_a) == n
        for x, y, wx, wy in zip(got_a, got_b, want_a, want_b):
            assert_same_batch(x, wx)
            assert_same_batch(y, wy)


def test_a_block_is_reused_only_once_its_batch_is_let_go():
    blocks = BatchBlocks(max_blocks=2)
    specs = [("x", (4, 3), np.dtype(np.float32))]
    first = blocks.take(specs)
    first.arrays["x"][:] = 1
    batch = first.batch({}, ["x"], in_block=["x"])
    second = blocks.take(specs)  # the first block is held by the batch: another one
    second.arrays["x"][:] = 2
    third = blocks.take(specs)  # both held: fresh memory, not a third block
    third.arrays["x"][:] = 3
    assert len(blocks._blocks) == 2
    assert batch["x"].eq(1).all() and second.arrays["x"].min() == 2
    del first, batch
    again = blocks.take(specs)  # the first block is free again
    assert np.shares_memory(again.arrays["x"], np.frombuffer(blocks._blocks[0].memory, np.uint8))
