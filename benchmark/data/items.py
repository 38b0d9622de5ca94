"""Training/evaluation items of an index: one dict of arrays per request, scenes read on demand.

Item keys (``ITEM_KEYS``): ``raster`` float32 (C, H, W) (absent when no raster config is given),
``ground_truth`` float32 (25, 2) metres in the agent frame (zeros where ``has_ground_truth`` is
False: a scene whose futures were held back), ``has_ground_truth`` bool, ``history`` float32 (25, 2)
past positions oldest first, ``history_mask`` bool (25,), ``velocity`` float32 (2,) m/s and
``acceleration`` float32 (2,) m/s^2 in the agent frame, ``scene_id`` str, ``track_id`` int,
``is_ood`` bool.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmark.data.arrays import FUTURE_STEPS, PAST_STEPS, SceneArrays
from benchmark.data.errors import SceneError
from benchmark.data.render import RasterConfig, SceneRenderer
from benchmark.data.requests import Request, extract_request
from benchmark.data.scene_io import read_scene_arrays
from benchmark.data.splits import RequestIndex

RasterSource = Callable[[np.ndarray], None]  # writes one request's raster into a (C, H, W) float32 array

ITEM_KEYS = ("raster", "ground_truth", "has_ground_truth", "history", "history_mask", "velocity",
             "acceleration", "scene_id", "track_id", "is_ood")


def batch_specs(n: int, raster_config: RasterConfig | None) -> list[tuple[str, tuple[int, ...], np.dtype]]:
    """(key, shape, dtype) of the batch arrays of ``n`` items (the list-valued keys excluded), in item order."""
    specs = [("ground_truth", (n, FUTURE_STEPS, 2), np.float32), ("has_ground_truth", (n,), np.bool_),
             ("history", (n, PAST_STEPS, 2), np.float32), ("history_mask", (n, PAST_STEPS), np.bool_),
             ("velocity", (n, 2), np.float32), ("acceleration", (n, 2), np.float32), ("is_ood", (n,), np.bool_)]
    if raster_config is not None:
        specs.append(("raster", (n, *raster_config.shape), np.float32))
    return [(key, shape, np.dtype(dtype)) for key, shape, dtype in specs]


class SceneReader:
    """Reads the scenes of an index when asked, keeping the last ``capacity`` converted scenes.

    Holds no open file between calls, so a copy in each data-loader worker is independent;
    requests are grouped by scene in an index, so reading them in order converts each scene once.

    Args:
        index: the requests.
        raster_config: raster geometry, or None to make items without ``raster``.
        capacity: converted scenes kept (with their renderer).
    """

    def __init__(self, index: RequestIndex, raster_config: RasterConfig | None = RasterConfig(), capacity: int = 2):
        self.index = index
        self.raster_config = raster_config
        self.capacity = capacity
        self._scenes: OrderedDict[int, tuple[SceneArrays, SceneRenderer | None]] = OrderedDict()

    def scene(self, s: int) -> tuple[SceneArrays, SceneRenderer | None]:
        """Scene ``s`` of the index as arrays, with its renderer when rasters are drawn."""
        hit = self._scenes.get(s)
        if hit is not None:
            self._scenes.move_to_end(s)
            return hit
        arrays = read_scene_arrays(self.index.scene_path(s))
        renderer = SceneRenderer(arrays, self.raster_config) if self.raster_config is not None else None
        self._scenes[s] = (arrays, renderer)
        if len(self._scenes) > self.capacity:
            self._scenes.popitem(last=False)
        return arrays, renderer

    def request(self, i: int) -> tuple[Request, SceneRenderer | None]:
        """Request ``i`` of the index, with the renderer of its scene."""
        s = int(self.index.request_scene[i])
        arrays, renderer = self.scene(s)
        try:
            request = extract_request(arrays, int(self.index.track_id[i]), is_ood=bool(self.index.scene_is_ood[s]))
        except SceneError as error:
            raise error.at(self.index.scene_path(s)) from None
        return request, renderer

    def item(self, i: int, raster: RasterSource | None = None, shape: tuple[int, ...] | None = None) -> dict[str, Any]:
        """The item dict of request ``i`` (see the module docstring).

        Args:
            i: request row.
            raster: writes the request's raster into the (C, H, W) float32 array it is given (a cache);
                drawn when None and a config is set.
            shape: the raster's (C, H, W) when ``raster`` is given without a raster config.
        """
        specs = batch_specs(1, self.raster_config)
        if raster is not None and self.raster_config is None:
            specs.append(("raster", (1, *shape), np.dtype(np.float32)))
        out = {key: np.empty(shape, dtype) for key, shape, dtype in specs}
        scene_id, track_id = self.fill(i, out, 0, raster)
        item: dict[str, Any] = {key: out[key][0] for key in ("ground_truth", "has_ground_truth", "history",
                                                             "history_mask", "velocity", "acceleration")}
        item["has_ground_truth"] = bool(item["has_ground_truth"])
        item.update(scene_id=scene_id, track_id=track_id, is_ood=bool(out["is_ood"][0]))
        if "raster" in out:
            item["raster"] = out["raster"][0]
        return item

    def fill(self, i: int, out: dict[str, np.ndarray], b: int, raster: RasterSource | None = None) -> tuple[str, int]:
        """Write request ``i`` into row ``b`` of batch arrays, the same values as :meth:`item`.

        Args:
            i: request row.
            out: arrays (B, ...) under the item keys of :func:`batch_specs`; ``raster`` is filled
                when present (by ``raster`` if given, else drawn).
            b: the row to write.
            raster: writes the request's raster into the (C, H, W) array it is given (a cache).

        Returns:
            (scene_id, track_id) of the request.
        """
        request, renderer = self.request(i)
        has_gt = request.ground_truth is not None
        if has_gt:
            out["ground_truth"][b] = request.ground_truth  # the same float64 -> float32 cast as astype
        else:
            out["ground_truth"][b] = 0.0
        out["has_ground_truth"][b] = has_gt
        out["history"][b] = request.history
        out["history_mask"][b] = request.history_mask
        out["velocity"][b] = request.velocity
        out["acceleration"][b] = request.acceleration
        out["is_ood"][b] = request.is_ood
        if "raster" in out:
            if raster is not None:
                raster(out["raster"][b])
            else:
                renderer.render(request.state, out=out["raster"][b])
        return request.scene_id, request.track_id

    def __getstate__(self) -> dict[str, Any]:
        # converted scenes are a per-process cache; a worker starts with none
        return {**self.__dict__, "_scenes": OrderedDict()}
