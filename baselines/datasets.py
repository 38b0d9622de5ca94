"""The datasets the baselines train and predict on: named splits of a dataset folder, the embedded
default benchmark, and the identity of training data that run folders are keyed by."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from benchmark.errors import BenchmarkError


def open_split(data_dir: str | os.PathLike[str], split: str, raster: bool = True,
               raster_cache: str | os.PathLike[str] | None = None) -> Any:
    """The torch dataset of a named split (``train``, ``dev``, ``eval``, ``dev_in``, ...) of a dataset folder.

    Args:
        raster: draw the 17 x 128 x 128 rasters (the data layer's default ``RasterConfig``); False for
            baselines that do not look at them.
        raster_cache: a folder for lossless raster caches (:mod:`benchmark.data.raster_cache`): the split's
            rasters are drawn once into ``<raster_cache>/<split>-<key>/`` (or found there) and read back.
    """
    from benchmark.data.raster_cache import build_raster_cache, cache_key
    from benchmark.data.render import RasterConfig
    from benchmark.data.torch_dataset import RequestDataset

    dataset = RequestDataset(Path(data_dir), split=split, raster_config=RasterConfig() if raster else None)
    if raster_cache is None or not raster:
        return dataset
    index, config = dataset.index, dataset.raster_config
    path = build_raster_cache(index, config, Path(raster_cache) / f"{split}-{cache_key(index, config)[:16]}")
    return RequestDataset(index, raster_config=config, raster_cache=path)


def default_data_dir() -> Path:
    """The embedded default benchmark (simulated with SUMO on first use, then cached)."""
    from benchmark.world.generate import ensure_benchmark  # the package-level lazy export recurses on first use

    return Path(ensure_benchmark("default"))


def data_fingerprint(dataset: Any) -> str:
    """Identifies training data: the split and the folder index's fingerprint of a ``RequestDataset``
    (which changes when any scene file or the tags file does), or a dataset's own ``fingerprint``."""
    index = getattr(dataset, "index", None)
    if index is not None and getattr(index, "fingerprint", ""):
        return f"{index.split}:{index.n}:{index.fingerprint}"
    own = getattr(dataset, "fingerprint", None)
    if own is None:
        raise BenchmarkError(f"cannot tell which data a {type(dataset).__name__} holds: it has no fingerprint")
    return str(own)


def whole_scenes(index: Any, requests: int, seed: int) -> Any:
    """The scenes of a ``RequestIndex`` in a seeded random order, whole, until at least ``requests``
    requests are in (all of them when it holds fewer): a smaller training set that keeps scenes intact,
    and holds every smaller one drawn with the same seed."""
    import numpy as np

    order = np.random.default_rng(seed).permutation(index.num_scenes)
    counts = np.bincount(index.request_scene, minlength=index.num_scenes)[order]
    keep = np.zeros(index.num_scenes, bool)
    keep[order[: int(np.searchsorted(np.cumsum(counts), requests)) + 1]] = True
    return index.select(scenes=keep)
