"""Shifts dataset folders: scenes, canonical splits, requests in the agent frame, rasters.

Importing this package needs neither torch nor OpenCV (the renderer imports OpenCV when it draws).
``RequestDataset``, ``collate`` and ``make_loader`` come from :mod:`benchmark.data.torch_dataset`,
imported (with torch) the first time one of them is asked for.
"""

from __future__ import annotations

from typing import Any

from benchmark.data.arrays import (
    FUTURE_STEPS, PAST_STEPS, SCENE_TAG_FIELDS, TRAJECTORY_TAGS, SceneArrays, scene_to_arrays,
)
from benchmark.data.errors import SceneError
from benchmark.data.folders import read_tags_file, write_dataset_split
from benchmark.data.ground_truth import ground_truth_for, index_ground_truth
from benchmark.data.index import FolderIndex, load_folder_index
from benchmark.data.items import ITEM_KEYS, SceneReader
from benchmark.data.raster_cache import RasterCache, build_raster_cache, open_raster_cache
from benchmark.data.render import CHANNELS, RasterConfig, SceneRenderer, channel_names, render_request
from benchmark.data.requests import AgentState, Request, extract_request, latest_state, to_agent_frame
from benchmark.data.scene_io import parse_scene, read_scene, read_scene_arrays, write_scene
from benchmark.data.splits import SPLITS, RequestIndex, open_folder, open_split

_TORCH = {"RequestDataset", "collate", "make_loader", "request_order", "SeededSampler"}


def __getattr__(name: str) -> Any:
    if name in _TORCH:
        from benchmark.data import torch_dataset

        return getattr(torch_dataset, name)
    raise AttributeError(f"module 'benchmark.data' has no attribute {name!r}")


__all__ = [
    "AgentState", "CHANNELS", "FUTURE_STEPS", "FolderIndex", "ITEM_KEYS", "PAST_STEPS", "RasterConfig", "Request",
    "RequestIndex", "SCENE_TAG_FIELDS", "SPLITS", "SceneArrays", "SceneError", "SceneReader", "SceneRenderer",
    "RasterCache", "TRAJECTORY_TAGS", "build_raster_cache", "channel_names", "extract_request", "ground_truth_for",
    "index_ground_truth", "latest_state", "load_folder_index", "open_folder", "open_raster_cache", "open_split",
    "parse_scene", "read_scene", "read_scene_arrays", "read_tags_file", "render_request", "scene_to_arrays",
    "to_agent_frame",
    "write_dataset_split", "write_scene", *sorted(_TORCH),
]
