"""PyTorch access to an index: a map-style dataset of request items, a collate function, samplers.

Import this module only where torch is wanted; ``benchmark.data`` itself never imports torch.
Items are the dicts of :mod:`benchmark.data.items` with arrays as tensors. A DataLoader fetches a
batch through :meth:`RequestDataset.__getitems__`, which writes the items straight into the arrays of
the batch; :func:`collate` then returns those arrays as they are.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler, default_collate, get_worker_info

from benchmark.data.batch_memory import BatchArrays, BatchBlocks
from benchmark.data.items import ITEM_KEYS, SceneReader, batch_specs
from benchmark.data.raster_cache import RasterCache, open_raster_cache
from benchmark.data.render import RasterConfig
from benchmark.data.splits import RequestIndex, open_split

_LIST_KEYS = ("scene_id", "track_id")  # kept as Python lists by collate


class RequestDataset(Dataset):
    """The requests of an index as items (see :data:`ITEM_KEYS`).

    Worker-safe: no file stays open between items and the per-process caches (converted scenes,
    the memory-mapped raster cache) are dropped when the dataset is sent to a worker.

    Args:
        index: a :class:`~benchmark.data.splits.RequestIndex`, or a dataset folder with ``split``.
        split: the split name when ``index`` is a folder; None with an index.
        raster_config: raster geometry, by default the paper's 17 x 128 x 128 at 1 m per pixel; None for
            items without ``raster`` (e.g. for a constant-velocity model).
        raster_cache: a folder made by :func:`~benchmark.data.raster_cache.build_raster_cache` for
            this index and config; rasters are then read from it (lossless: bitwise the drawn ones).
        skip_invalid: passed to :func:`~benchmark.data.splits.open_split` when opening a folder.
        scene_cache_size: converted scenes kept per process.
    """

    def __init__(
        self,
        index: RequestIndex | str | os.PathLike[str],
        split: str | None = None,
        raster_config: RasterConfig | None = RasterConfig(),
        *,
        raster_cache: str | os.PathLike[str] | None = None,
        skip_invalid: bool = False,
        scene_cache_size: int = 2,
    ) -> None:
        if isinstance(index, RequestIndex):
            if split is not None:
                raise ValueError(f"split={split!r} is for a dataset folder; the index given is split {index.split!r}")
        elif split is None:
            raise ValueError("RequestDataset needs split= when given a dataset folder")
        else:
            index = open_split(Path(index), split, skip_invalid=skip_invalid)
        if raster_cache is not None and raster_config is None:
            raise ValueError("a raster cache needs the raster_config it was built with")
        self.index = index
        self.raster_config = raster_config
        self.raster_cache = None if raster_cache is None else Path(raster_cache)
        if self.raster_cache is not None:
            open_raster_cache(self.raster_cache, index, raster_config)  # fail now, not in a worker
        self._reader = SceneReader(index, None if self.raster_cache is not None else raster_config,
                                   capacity=scene_cache_size)
        self._rasters: RasterCache | None = None
        self._blocks: BatchBlocks | None = None  # a loader worker's batch memory

    def __len__(self) -> int:
        return self.index.n

    def _check(self, i: int) -> None:
        if not 0 <= i < len(self):
            raise IndexError(f"request {i} out of range for {len(self)} requests")

    def _cached_raster(self, i: int) -> Any:
        """What writes request ``i``'s raster from the cache, or None without one."""
        if self.raster_cache is None:
            return None
        if self._rasters is None:  # checked against the index in __init__; a worker only maps it
            self._rasters = RasterCache(self.raster_cache, self.raster_config.shape)
        return functools.partial(self._rasters.read, i)

    def __getitem__(self, i: int) -> dict[str, Any]:
        self._check(i)
        item = self._reader.item(i, self._cached_raster(i), self.raster_config and self.raster_config.shape)
        return {k: torch.from_numpy(np.ascontiguousarray(v)) if isinstance(v, np.ndarray) else v
                for k, v in item.items()}

    def __getitems__(self, indices: list[int]) -> list[dict[str, Any]]:
        """The items of ``indices`` (what a DataLoader asks for one batch), written straight into the
        arrays of the batch, which :func:`collate` then hands out without stacking them again. In a
        loader worker the arrays live in reused memory that goes to the main process without a copy
        (:mod:`benchmark.data.batch_memory`)."""
        for i in indices:
            self._check(i)
        specs = batch_specs(len(indices), self.raster_config)
        if get_worker_info() is None:
            arrays = BatchArrays.fresh(specs)
        else:
            if self._blocks is None or self._blocks.pid != os.getpid():  # each worker has its own
                self._blocks = BatchBlocks()
            arrays = self._blocks.take(specs)
        ids = [self._reader.fill(int(i), arrays.arrays, b, self._cached_raster(int(i))) for b, i in enumerate(indices)]
        return RequestBatch(arrays, ids)

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_rasters": None, "_blocks": None}


class RequestBatch(list):
    """The items of one batch as :meth:`RequestDataset.__getitems__` returns them: a list of item
    dicts (tensors viewing rows of the batch arrays), and the batch arrays for :func:`collate`."""

    def __init__(self, arrays: BatchArrays, ids: list[tuple[str, int]]) -> None:
        rows = {key: torch.from_numpy(a) for key, a in arrays.arrays.items()}
        order = [k for k in ITEM_KEYS[1:] if k in _LIST_KEYS or k in rows] + (["raster"] if "raster" in rows else [])
        columns = {key: arrays.arrays[key].tolist() if t.dim() == 1 else t.unbind(0) for key, t in rows.items()}
        columns["scene_id"], columns["track_id"] = [s for s, _ in ids], [t for _, t in ids]
        items = [{key: columns[key][b] for key in order} for b in range(len(ids))]
        super().__init__(items)
        self._arrays, self._order, self._originals = arrays, order, [dict(item) for item in items]

    def _intact(self) -> bool:
        """True when the list and its items are as made (then the batch arrays are their stack)."""
        return len(self) == len(self._originals) and all(
            item.keys() == orig.keys() and all(item[k] is v for k, v in orig.items())
            for item, orig in zip(self, self._originals))

    def collated(self) -> dict[str, Any] | None:
        """The batch dict without stacking, or None when the items were changed."""
        if not self._intact():
            return None
        # only the rasters stay in batch memory: a small array kept by the caller (the futures of every
        # batch, say) must not keep the rasters of its batch alive
        return self._arrays.batch({key: [item[key] for item in self] for key in _LIST_KEYS}, self._order,
                                  in_block=("raster",))


def collate(items: list[dict[str, Any]]) -> dict[str, Any]:
    """Stack a list of items into a batch: tensors stacked along a new dim 0 (B, ...), bools into a
    (B,) bool tensor, ``scene_id`` and ``track_id`` kept as lists of str and int. Items from
    :meth:`RequestDataset.__getitems__`, unchanged, are already stacked: their batch arrays are
    returned without a copy (the same values, dtypes and key order)."""
    if isinstance(items, RequestBatch):
        batch = items.collated()
        if batch is not None:
            return batch
    in_worker = get_worker_info() is not None
    batch: dict[str, Any] = {}
    for key in items[0]:
        values = [item[key] for item in items]
        if key in _LIST_KEYS:
            batch[key] = values
        elif in_worker or not isinstance(values[0], torch.Tensor):
            # in a worker, default_collate stacks straight into shared memory, saving a copy
            batch[key] = default_collate(values)
        else:
            # in the main process torch.stack runs on the intra-op threads, which for this memory-bound
            # copy costs many times the CPU of one numpy copy and competes with training
            batch[key] = torch.from_numpy(np.stack([v.numpy() for v in values]))
    return batch


def request_order(index: RequestIndex, seed: int, *, grouped: bool = True) -> np.ndarray:
    """(N,) int64 a seeded permutation of the requests.

    Args:
        index: the requests.
        seed: the permutation's seed; the same seed gives the same order.
        grouped: shuffle the scenes and the requests within each scene, but keep each scene's
            requests together, so that a worker converts each scene once (a full shuffle reads a
            scene per item, several times slower without a raster cache).
    """
    rng = np.random.default_rng(seed)
    if not grouped:
        return rng.permutation(index.n)
    scenes, starts = np.unique(index.request_scene, return_index=True)
    bounds = np.append(starts, index.n)
    blocks = [rng.permutation(np.arange(bounds[k], bounds[k + 1])) for k in range(len(scenes))]
    return np.concatenate([blocks[k] for k in rng.permutation(len(blocks))]) if blocks else np.zeros(0, np.int64)


class SeededSampler(Sampler[int]):
    """Yields :func:`request_order` for ``seed + epoch``; call :meth:`set_epoch` between epochs."""

    def __init__(self, index: RequestIndex, seed: int = 0, *, grouped: bool = True) -> None:
        self.index, self.seed, self.grouped, self.epoch = index, seed, grouped, 0

    def set_epoch(self, epoch: int) -> None:
        """Use the order of ``epoch``."""
        self.epoch = epoch

    def __iter__(self) -> Iterator[int]:
        return iter(request_order(self.index, self.seed + self.epoch, grouped=self.grouped).tolist())

    def __len__(self) -> int:
        return self.index.n


def make_loader(
    dataset: RequestDataset,
    batch_size: int,
    *,
    shuffle: bool = False,
    seed: int = 0,
    grouped: bool = True,
    num_workers: int = 0,
    drop_last: bool = False,
) -> DataLoader:
    """A DataLoader over ``dataset`` with :func:`collate`: in index order, or seeded-shuffled
    (:class:`SeededSampler`) when ``shuffle``. The same seed gives the same batches."""
    sampler = SeededSampler(dataset.index, seed, grouped=grouped) if shuffle else None
    return DataLoader(dataset, batch_size=batch_size, sampler=sampler, shuffle=False, num_workers=num_workers,
                      collate_fn=collate, drop_last=drop_last, persistent_workers=num_workers > 0)


__all__ = ["ITEM_KEYS", "RequestDataset", "collate", "make_loader", "request_order", "SeededSampler"]
