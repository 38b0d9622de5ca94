"""A lossless on-disk cache of the rasters of an index: each raster's nonzero entries, memory-mapped.

The rasters are sparse (on the default benchmark a channel has 0-25% of its pixels nonzero, a few
percent over all 17), so the cache keeps, for every request, the flat positions (uint32, into
C x H x W) and the float32 values of its nonzero entries. A cached raster is bitwise the rendered
one; at 17 x 128 x 128 a request takes about 90 kB instead of the 1.1 MB of a dense float32 raster.

The cache is a folder: ``offsets.npy`` (N + 1,) int64 (request i owns entries ``offsets[i] ..
offsets[i + 1]``), ``positions.u32`` and ``values.f32`` (the entries, raw little-endian) and
``key.json``: the index's fingerprint, its requests, the raster config and the renderer's version; a
cache whose key differs is not used. The folder is written under a temporary name and renamed when
complete, so an interrupted build leaves no cache that looks whole.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from benchmark.data.errors import SceneError
from benchmark.data.index import parallel_map
from benchmark.data.render import RENDERER_VERSION, RasterConfig, SceneRenderer
from benchmark.data.requests import latest_state
from benchmark.data.scene_io import read_scene_arrays
from benchmark.data.splits import RequestIndex
from benchmark.errors import BenchmarkError

FORMAT = "sparse-float32-v1"


def cache_key(index: RequestIndex, config: RasterConfig) -> str:
    """sha256 of what the cached rasters depend on: the data fingerprint, the requests, the config, the
    renderer's version and the cache format."""
    digest = hashlib.sha256(index.fingerprint.encode())
    digest.update(f"renderer {RENDERER_VERSION} format {FORMAT}".encode())
    digest.update(json.dumps(dataclasses.asdict(config), sort_keys=True).encode())
    digest.update(np.ascontiguousarray(index.request_scene_id.astype(str)).tobytes())
    digest.update(np.ascontiguousarray(index.track_id).tobytes())
    return digest.hexdigest()


def _render(jobs: list[tuple[RasterConfig, str, np.ndarray]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The nonzero entries (positions, values) of every request of some scenes (in a worker)."""
    out = []
    for config, scene_path, track_ids in jobs:
        arrays = read_scene_arrays(scene_path)
        raster = np.empty(config.shape, np.float32)
        try:
            renderer = SceneRenderer(arrays, config)
            for track_id in track_ids:
                renderer.render(latest_state(arrays, int(track_id)), out=raster)
                flat = raster.reshape(-1)
                positions = np.flatnonzero(flat).astype(np.uint32)
                out.append((positions, flat[positions]))
        except SceneError as error:
            raise error.at(scene_path) from None
    return out


def build_raster_cache(index: RequestIndex, config: RasterConfig, path: str | os.PathLike[str], *,
                       workers: int | None = None) -> Path:
    """Render every request of ``index`` into the cache folder ``path``, in ``workers`` processes.

    Returns:
        ``path``. An existing cache with the same key is kept as it is; one with another key is replaced.
    """
    path = Path(path)
    key = cache_key(index, config)
    if _valid(path, key, index.n):
        return path
    if int(np.prod(config.shape)) >= 2**32:
        raise BenchmarkError(f"a raster of {config.shape} has too many entries for the cache's uint32 positions")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        scenes, starts = np.unique(index.request_scene, return_index=True)
        bounds = np.append(starts, index.n)
        jobs = [(config, str(index.scene_path(s)), index.track_id[bounds[k] : bounds[k + 1]])
                for k, s in enumerate(scenes)]
        offsets = np.zeros(index.n + 1, np.int64)
        with open(tmp / "positions.u32", "wb") as positions, open(tmp / "values.f32", "wb") as values:
            for i, (where, what) in enumerate(parallel_map(_render, jobs, workers, chunk=32)):
                positions.write(where.astype("<u4").tobytes())
                values.write(what.astype("<f4").tobytes())
                offsets[i + 1] = offsets[i] + len(where)
        np.save(tmp / "offsets.npy", offsets)
        (tmp / "key.json").write_text(json.dumps({"key": key, "n": index.n, "shape": list(config.shape),
                                                  "format": FORMAT, "split": index.split}))
        _replace(tmp, path, key, index.n)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return path


def _replace(tmp: Path, path: Path, key: str, n: int) -> None:
    """Rename the finished folder onto ``path``; a stale cache there goes first, and when another process
    (another rank) got there first with the same cache, that one stays and ``tmp`` goes."""
    if path.exists() and not _valid(path, key, n):
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    try:
        os.replace(tmp, path)
    except OSError:
        if not _valid(path, key, n):
            raise
        shutil.rmtree(tmp, ignore_errors=True)


def _valid(path: Path, key: str, n: int) -> bool:
    try:
        meta = json.loads((path / "key.json").read_text())
    except (OSError, ValueError):
        return False
    return meta.get("key") == key and meta.get("n") == n


class RasterCache:
    """The cached rasters of one index, read-only and memory-mapped (opened anew in each process)."""

    def __init__(self, path: Path, shape: tuple[int, ...]) -> None:
        self.path, self.shape = path, tuple(shape)
        self.offsets = np.load(path / "offsets.npy")
        self.positions = _entries(path / "positions.u32", "<u4")
        self.values = _entries(path / "values.f32", "<f4")

    @property
    def nbytes(self) -> int:
        """Bytes on disk of the cache's three arrays."""
        return int(self.offsets.nbytes + self.positions.nbytes + self.values.nbytes)

    def read(self, i: int, out: np.ndarray) -> None:
        """Write raster ``i`` into ``out`` (C, H, W) float32: zeros, then its nonzero entries."""
        if not out.flags.c_contiguous or out.shape != self.shape:
            raise ValueError(f"out must be a C-contiguous array of shape {self.shape}")
        start, end = self.offsets[i], self.offsets[i + 1]
        flat = out.reshape(-1)  # a view of out
        flat[:] = 0.0
        flat[self.positions[start:end]] = self.values[start:end]

    def raster(self, i: int) -> np.ndarray:
        """Raster ``i`` as a new (C, H, W) float32 array."""
        out = np.empty(self.shape, np.float32)
        self.read(i, out)
        return out


def _entries(path: Path, dtype: str) -> np.ndarray:
    if path.stat().st_size == 0:  # np.memmap refuses an empty file
        return np.zeros(0, dtype)
    return np.memmap(path, dtype=dtype, mode="r")


def open_raster_cache(path: str | os.PathLike[str], index: RequestIndex, config: RasterConfig) -> RasterCache:
    """The cached rasters of ``index``.

    Raises:
        BenchmarkError: the cache is missing or was built for other data, requests or config.
    """
    path = Path(path)
    if not _valid(path, cache_key(index, config), index.n):
        raise BenchmarkError(f"raster cache {path} is missing or was built for other data, requests or raster "
                             "config; build it with build_raster_cache")
    with contextlib.suppress(OSError):
        return RasterCache(path, config.shape)
    raise BenchmarkError(f"raster cache {path} is incomplete; remove it and build it again")
