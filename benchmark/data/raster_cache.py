"""An on-disk cache of the rasters of an index: one float16 ``.npy`` array (N, C, H, W), memory-mapped.

Size: N x C x H x W x 2 bytes (17 x 128 x 128 -> 557,056 bytes per request; 1 GB holds ~1,900
requests). A JSON file beside it (``<path>.json``) records the key: the index's fingerprint, its
requests, the raster config and the renderer's version; a cache whose key differs is not used. Both
files are written atomically (the array under a temporary name, renamed when complete). float16 keeps
~3 significant digits: channel values up to a few tens (speeds) round by at most ~0.02.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np

from benchmark.data.errors import SceneError
from benchmark.data.index import parallel_map
from benchmark.data.render import RENDERER_VERSION, RasterConfig, SceneRenderer
from benchmark.data.requests import latest_state
from benchmark.data.scene_io import read_scene_arrays
from benchmark.data.splits import RequestIndex
from benchmark.errors import BenchmarkError
from benchmark.io import atomic_path, atomic_write_text

DTYPE = np.float16


def cache_bytes(n: int, config: RasterConfig) -> int:
    """Bytes of the cache array for ``n`` requests: N x C x H x W x 2 (plus a 128-byte .npy header)."""
    c, h, w = config.shape
    return n * c * h * w * np.dtype(DTYPE).itemsize


def cache_key(index: RequestIndex, config: RasterConfig) -> str:
    """sha256 of what the cached rasters depend on: the data fingerprint, the requests, the config and
    the renderer's version."""
    digest = hashlib.sha256(index.fingerprint.encode())
    digest.update(f"renderer {RENDERER_VERSION}".encode())
    digest.update(json.dumps(dataclasses.asdict(config), sort_keys=True).encode())
    digest.update(np.ascontiguousarray(index.request_scene_id.astype(str)).tobytes())
    digest.update(np.ascontiguousarray(index.track_id).tobytes())
    return digest.hexdigest()


def _meta_path(path: Path) -> Path:
    return path.with_name(path.name + ".json")


def _fill(jobs: list[tuple[str, RasterConfig, str, np.ndarray, int]]) -> list[int]:
    """Render the requests of some scenes into rows ``start ..`` of the cache file (in a worker)."""
    done = []
    for tmp, config, scene_path, track_ids, start in jobs:
        out = np.load(tmp, mmap_mode="r+")
        arrays = read_scene_arrays(scene_path)
        try:
            renderer = SceneRenderer(arrays, config)
            for k, track_id in enumerate(track_ids):
                out[start + k] = renderer.render(latest_state(arrays, int(track_id)))
        except SceneError as error:
            raise error.at(scene_path) from None
        out.flush()
        del out
        done.append(len(track_ids))
    return done


def build_raster_cache(
    index: RequestIndex,
    config: RasterConfig,
    path: str | os.PathLike[str],
    *,
    workers: int | None = None,
) -> Path:
    """Render every request of ``index`` into the cache file ``path`` (``.npy``), in ``workers`` processes.

    Returns:
        ``path``. An existing cache with the same key is kept as it is.
    """
    path = Path(path)
    key = cache_key(index, config)
    if _valid(path, key, index.n, config):
        return path
    with atomic_path(path) as tmp:
        arr = np.lib.format.open_memmap(tmp, mode="w+", dtype=DTYPE, shape=(index.n, *config.shape))
        del arr  # workers open the file themselves
        scenes, starts = np.unique(index.request_scene, return_index=True)
        bounds = np.append(starts, index.n)
        jobs = [(str(tmp), config, str(index.scene_path(s)), index.track_id[bounds[k] : bounds[k + 1]], int(bounds[k]))
                for k, s in enumerate(scenes)]
        sum(parallel_map(_fill, jobs, workers, chunk=32))
    atomic_write_text(_meta_path(path), json.dumps({"key": key, "shape": [index.n, *config.shape],
                                                    "dtype": np.dtype(DTYPE).name, "split": index.split}))
    return path


def _valid(path: Path, key: str, n: int, config: RasterConfig) -> bool:
    try:
        meta = json.loads(_meta_path(path).read_text())
    except (OSError, ValueError):
        return False
    return path.exists() and meta.get("key") == key and meta.get("shape") == [n, *config.shape]


def open_raster_cache(path: str | os.PathLike[str], index: RequestIndex, config: RasterConfig) -> np.memmap:
    """The cached rasters (N, C, H, W) float16, read-only and memory-mapped.

    Raises:
        BenchmarkError: the cache is missing or was built for other data, requests or config.
    """
    path = Path(path)
    if not _valid(path, cache_key(index, config), index.n, config):
        raise BenchmarkError(f"raster cache {path} is missing or was built for other data, requests or raster "
                             "config; build it with build_raster_cache")
    return np.load(path, mmap_mode="r")
