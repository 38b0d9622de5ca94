"""A readable RGB picture of a raster: road grey, lanes coloured by availability, crosswalks pale,
vehicles and pedestrians bright, the agent highlighted. A true top view: +y (the agent's left) is up,
so rows are flipped with respect to the raster array."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from benchmark.data.folders import folder_names
from benchmark.data.items import SceneReader
from benchmark.data.render import MAP_CHANNELS, PEDESTRIAN_CHANNELS, VEHICLE_CHANNELS, RasterConfig
from benchmark.data.requests import Request
from benchmark.data.splits import open_folder, open_split
from benchmark.errors import BenchmarkError
from benchmark.io import atomic_path

BACKGROUND = (18, 18, 22)
ROAD = (78, 78, 84)
CROSSWALK = (150, 150, 120)
LANE = {2.0: (200, 200, 200), 1.0: (60, 200, 80), -1.0: (230, 60, 50), -2.0: (230, 170, 40), 0.0: (150, 90, 200)}
VEHICLE = (70, 150, 255)
PEDESTRIAN = (255, 90, 200)
AGENT = (255, 235, 0)


def raster_to_rgb(raster: np.ndarray, config: RasterConfig, agent: np.ndarray | None = None) -> np.ndarray:
    """Compose a (C, H, W) raster into an (H, W, 3) uint8 picture (prediction-time frame only).

    Args:
        raster: (C, H, W) as drawn with ``config``.
        config: its geometry (tells where the prediction-time channels are).
        agent: optional (H, W) bool footprint of the agent, drawn on top.
    """
    h = config.history_steps
    vehicles = raster[len(VEHICLE_CHANNELS) * h]
    pedestrians = raster[len(VEHICLE_CHANNELS) * (h + 1) + len(PEDESTRIAN_CHANNELS) * h]
    m = raster[raster.shape[0] - len(MAP_CHANNELS) :]
    rgb = np.empty((*raster.shape[1:], 3), dtype=np.uint8)
    rgb[:] = BACKGROUND
    rgb[m[7] > 0] = ROAD
    rgb[m[0] > 0] = CROSSWALK
    lanes = m[4] > 0
    for value, colour in LANE.items():
        rgb[lanes & (m[2] == value)] = colour
    rgb[vehicles > 0] = VEHICLE
    rgb[pedestrians > 0] = PEDESTRIAN
    if agent is not None:
        rgb[agent] = AGENT
    return rgb[::-1]


def write_png(rgb: np.ndarray, path: str | os.PathLike[str], scale: int = 4) -> None:
    """Write an (H, W, 3) RGB picture as PNG, each pixel enlarged to ``scale`` x ``scale``, atomically.

    Raises:
        BenchmarkError: ``path`` does not end in ``.png``, or ``scale`` < 1.
    """
    import cv2

    if not str(path).lower().endswith(".png") or scale < 1:
        raise BenchmarkError(f"the picture must be a .png file with scale >= 1; got {path} at scale {scale}")
    big = np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1)
    ok, data = cv2.imencode(".png", np.ascontiguousarray(big[..., ::-1]))
    if not ok:
        raise BenchmarkError(f"OpenCV could not encode the picture for {path}")
    with atomic_path(path) as tmp:
        tmp.write_bytes(data.tobytes())


@dataclass(frozen=True, eq=False)
class Picture:
    """A rendered request: the raw raster (C, H, W) float32, its picture (H, W, 3) uint8, the request."""

    raster: np.ndarray
    rgb: np.ndarray
    request: Request
    split: str


def picture(
    root: str | os.PathLike[str],
    scene_id: str,
    *,
    track_id: int | None = None,
    split: str | None = None,
    config: RasterConfig = RasterConfig(),
    skip_invalid: bool = False,
) -> Picture:
    """Render a request of scene ``scene_id`` (its first valid request unless ``track_id`` is given).

    Args:
        root: dataset folder.
        scene_id: the scene's id.
        track_id: the vehicle; default the scene's first valid request.
        split: a named split or folder to look in; default every folder of ``root``.
        config: raster geometry.
        skip_invalid: as :func:`~benchmark.data.splits.open_split`.

    Raises:
        BenchmarkError: the scene is not found, or has no valid request for ``track_id``.
    """
    names = [split] if split is not None else folder_names(root)
    for name in names:
        index = (open_split(root, name, skip_invalid=skip_invalid) if split is not None
                 else open_folder(root, name, skip_invalid=skip_invalid))
        rows = np.flatnonzero(index.scene_id == scene_id)
        if rows.size == 0:
            continue
        requests = np.flatnonzero(index.request_scene == rows[0])
        tracks = index.track_id[requests]
        if track_id is not None:
            requests = requests[tracks == track_id]
        if requests.size == 0:
            valid = ", ".join(map(str, tracks.tolist())) or "none"
            raise BenchmarkError(f"scene {scene_id!r} in {name} has no valid request for track {track_id}; "
                                 f"valid tracks: {valid}")
        reader = SceneReader(index, config)
        request, renderer = reader.request(int(requests[0]))
        raster = renderer.render(request.state)
        rgb = raster_to_rgb(raster, config, renderer.agent_mask(request.state))
        return Picture(raster, rgb, request, name)
    raise BenchmarkError(f"scene {scene_id!r} not found in {', '.join(names)} of {root}")
