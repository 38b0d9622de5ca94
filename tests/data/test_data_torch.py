import gc
import os
import pickle

import numpy as np
import pytest
import torch

from benchmark.data import (
    RasterConfig, SceneRenderer, build_raster_cache, latest_state, open_split, scene_to_arrays,
    write_dataset_split,
)
from benchmark.data.batch_memory import BLOCKS_SUPPORTED
from benchmark.data.scene_io import read_scene
from synthetic_scenes import random_scene
from benchmark.data.torch_dataset import RequestDataset, collate, make_loader, request_order
from benchmark.errors import BenchmarkError
from data_batches import SMALL, assert_same_batch, per_item_batch



@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    rng = np.random.default_rng(7)
    write_dataset_split(root, "development", [random_scene(rng, f"d{i}", n_vehicles=5, n_lanes=6) for i in range(6)])
    write_dataset_split(root, "evaluation", [random_scene(rng, "pub", n_vehicles=3, n_lanes=2, with_future=False)])
    return root


def test_items_have_the_documented_keys_types_and_shapes(root):
    ds = RequestDataset(root, "development", SMALL)
    item = ds[3]
    assert set(item) == {"raster", "ground_truth", "has_ground_truth", "history", "history_mask", "velocity",
                         "acceleration", "scene_id", "track_id", "is_ood"}
    assert item["raster"].dtype == torch.float32 and item["raster"].shape == (17, 32, 32)
    for key, shape in (("ground_truth", (25, 2)), ("history", (25, 2)), ("velocity", (2,)), ("acceleration", (2,))):
        assert item[key].dtype == torch.float32 and item[key].shape == shape
    assert item["history_mask"].dtype == torch.bool and item["history_mask"].shape == (25,)
    assert item["has_ground_truth"] is True and item["is_ood"] is False
    assert isinstance(item["scene_id"], str) and isinstance(item["track_id"], int)
    index = ds.index
    s = int(index.request_scene[3])
    arrays = scene_to_arrays(read_scene(index.scene_path(s)))
    expected = SceneRenderer(arrays, SMALL).render(latest_state(arrays, item["track_id"]))
    np.testing.assert_array_equal(item["raster"].numpy(), expected)
    assert "raster" not in RequestDataset(index, raster_config=None)[3]
    with pytest.raises(ValueError, match=r"split='dev' is for a dataset folder"):
        RequestDataset(index, "dev")
    assert RequestDataset(index, raster_config=SMALL)[3]["raster"].shape == (17, 32, 32)
    assert RequestDataset(root, "development", SMALL)[3]["track_id"] == item["track_id"]
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_scene_without_future_has_zero_ground_truth_flagged(root):
    item = RequestDataset(root, "evaluation", SMALL)[0]
    assert item["has_ground_truth"] is False and not item["ground_truth"].any()


def test_collate_stacks_tensors_and_keeps_ids_as_lists(root):
    ds = RequestDataset(root, "development", SMALL)
    batch = collate([ds[0], ds[1], ds[2]])
    assert batch["raster"].shape == (3, 17, 32, 32) and batch["ground_truth"].shape == (3, 25, 2)
    assert batch["history_mask"].shape == (3, 25) and batch["is_ood"].dtype == torch.bool
    assert batch["has_ground_truth"].tolist() == [True] * 3
    assert batch["scene_id"] == [ds[i]["scene_id"] for i in range(3)]
    assert batch["track_id"] == [ds[i]["track_id"] for i in range(3)]


def test_order_is_deterministic_under_a_seed(root):
    index = open_split(root, "development")
    a, b, c = request_order(index, 1), request_order(index, 1), request_order(index, 2)
    assert a.tolist() == b.tolist() and a.tolist() != c.tolist() and sorted(a.tolist()) == list(range(index.n))
    scenes = index.request_scene[a]
    assert (np.diff(scenes) != 0).sum() == len(set(scenes.tolist())) - 1  # each scene's requests stay together
    ds = RequestDataset(index, raster_config=None)
    first = [b["track_id"] for b in make_loader(ds, 4, shuffle=True, seed=5)]
    again = [b["track_id"] for b in make_loader(ds, 4, shuffle=True, seed=5)]
    assert first == again


def test_workers_give_the_same_batches_as_one_process(root):
    ds = RequestDataset(root, "development", SMALL)
    one = list(make_loader(ds, 5, shuffle=True, seed=3))
    two = list(make_loader(ds, 5, shuffle=True, seed=3, num_workers=2))
    assert [b["track_id"] for b in one] == [b["track_id"] for b in two]
    assert all(torch.equal(x["raster"], y["raster"]) for x, y in zip(one, two))
    state = pickle.loads(pickle.dumps(ds)).__dict__
    assert state["_rasters"] is None and len(state["_reader"]._scenes) == 0


def test_raster_cache_gives_the_drawn_rasters_bit_for_bit_in_a_fraction_of_the_dense_size(root, tmp_path):
    index = open_split(root, "development")
    path = build_raster_cache(index, SMALL, tmp_path / "rasters", workers=2)
    cached = RequestDataset(index, raster_config=SMALL, raster_cache=path)
    drawn = RequestDataset(index, raster_config=SMALL)
    for i in range(index.n):
        a, b = cached[i], drawn[i]
        assert a["raster"].dtype == torch.float32 and torch.equal(a["raster"], b["raster"])
        assert all(torch.equal(a[k], b[k]) for k in ("ground_truth", "history", "velocity", "acceleration"))
    batch_cached = collate(cached.__getitems__(list(range(index.n))))
    batch_drawn = collate(drawn.__getitems__(list(range(index.n))))
    assert torch.equal(batch_cached["raster"], batch_drawn["raster"])
    dense = index.n * 17 * 32 * 32 * 4
    on_disk = sum(f.stat().st_size for f in path.iterdir())
    assert 0 < on_disk < dense / 2
    mtime = (path / "key.json").stat().st_mtime_ns
    assert build_raster_cache(index, SMALL, path, workers=1) == path and (path / "key.json").stat().st_mtime_ns == mtime
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left
    with pytest.raises(BenchmarkError, match=r"rasters is missing or was built for other data"):
        RequestDataset(index, raster_config=RasterConfig(height_px=16, width_px=16), raster_cache=path)


def _per_item_batches(ds, order, batch_size):
    return [per_item_batch(ds, order[k : k + batch_size]) for k in range(0, len(order), batch_size)]


@pytest.mark.parametrize("num_workers", [0, 2])
@pytest.mark.parametrize("split,config", [("development", SMALL), ("evaluation", SMALL), ("development", None)])
def test_batched_loading_gives_the_batches_of_the_per_item_path(root, num_workers, split, config):
    ds = RequestDataset(root, split, config)
    loader = make_loader(ds, 3, shuffle=True, seed=4, num_workers=num_workers)
    expected = _per_item_batches(ds, list(loader.sampler), 3)
    for _ in range(2):  # the second epoch reuses the batch memory
        got = list(loader)  # all batches held at once: more than the reusable memory
        assert len(got) == len(expected)
        for a, b in zip(got, expected):
            assert_same_batch(a, b)
    for a, b in zip(loader, expected):  # each batch dropped before the next
        assert_same_batch(a, b)


@pytest.mark.parametrize("num_workers", [0, 2])
def test_a_kept_view_of_a_batch_is_never_overwritten(root, num_workers):
    ds = RequestDataset(root, "development", SMALL)
    loader = make_loader(ds, 2, num_workers=num_workers)
    batches = iter(loader)
    first = next(batches)
    raster, history = first["raster"][1], first["history"].numpy()[1:]
    raster_then, history_then = raster.clone(), history.copy()
    del first
    for _ in range(3):
        for _ in batches:
            pass
        batches = iter(loader)
    assert torch.equal(raster, raster_then) and np.array_equal(history, history_then)


def test_collate_of_changed_batched_items_stacks_what_it_is_given(root):
    ds = RequestDataset(root, "development", SMALL)
    items = ds.__getitems__([0, 1, 2])
    assert [item["track_id"] for item in items] == [ds[i]["track_id"] for i in range(3)]
    items[1]["raster"] = torch.zeros_like(items[1]["raster"])
    batch = collate(items)
    assert not batch["raster"][1].any() and torch.equal(batch["raster"][0], ds[0]["raster"])
    assert torch.equal(collate(ds.__getitems__([2, 0]))["raster"], torch.stack([ds[2]["raster"], ds[0]["raster"]]))
    with pytest.raises(IndexError, match="request 99 out of range"):
        ds.__getitems__([0, 99])


def _mapped_blocks() -> int:
    """Mappings of loader workers' batch blocks in this process."""
    with open("/proc/self/maps", encoding="utf-8") as f:
        return sum("memfd:benchmark-batch" in line for line in f)


@pytest.mark.skipif(not BLOCKS_SUPPORTED or not os.path.exists("/proc/self/maps"), reason="needs memfd and /proc")
def test_small_arrays_kept_from_every_batch_do_not_hold_the_rasters(root):
    # a prediction loop keeps the futures of every batch; they must not keep each batch's rasters alive
    ds = RequestDataset(root, "development", SMALL)
    loader = make_loader(ds, 2, num_workers=2)
    kept, mapped = [], 0
    for batch in loader:
        kept.append((batch["ground_truth"], batch["history"]))
        mapped = max(mapped, _mapped_blocks())
    del batch
    gc.collect()
    assert len(kept) > 1 and mapped >= 1  # the rasters did come through blocks
    assert _mapped_blocks() == 0  # and none is held by the small arrays kept
