"""The 17-channel agent-centred raster of the Shifts paper (App. E.1), drawn with OpenCV.

Channels (``CHANNELS``): 0 vehicle occupancy, 1-2 vehicle velocity and 3-4 acceleration (agent
frame), 5 vehicle yaw (the raw global yaw); 6 pedestrian occupancy, 7-8 pedestrian velocity;
9 crosswalk occupancy, 10 crosswalk availability; 11 lane availability, 12 lane direction, 13 lane
occupancy, 14 lane priority (lanes that give way), 15 lane speed limit (max_velocity / 15); 16 road
polygons. Vehicles (the ego last) and pedestrians are filled boxes rotated by their yaw, later boxes
over earlier ones; lanes are 1-pixel polylines; road polygons are one even-odd fill.

A point maps to ``pixel = round_half_even(p / resolution + size / 2 - 0.5)`` and lands at
``[channel, row = y, col = x]``. The official renderer asks OpenCV for ``LINE_AA``; OpenCV draws
anti-aliased only into 8-bit images and falls back to 8-connected drawing for the float32 maps, so
the official rasters have hard edges. This module passes the same flags with integer vertices and
reproduces them pixel for pixel; it only batches the work differently (one transform of all scene
points per request, boxes drawn once into a label image whose labels then fill all dynamic channels,
objects wholly outside the image skipped, per-scene light states computed once).

With ``history_steps = h`` the dynamic channels are drawn for the ``h`` earlier past steps too
(0.2 s apart), in the official layout for a track renderer group of ``h + 1`` steps followed by a
road-graph group of one step: vehicle groups oldest first (6 channels each), then pedestrian
groups oldest first (3 each), then the 8 map channels at the prediction time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.data.arrays import NOW, PAST_STEPS, SceneArrays
from benchmark.data.lights import crosswalk_availability, lane_availability
from benchmark.data.requests import AgentState, rotate_to_agent

VEHICLE_CHANNELS = ("vehicle_occupancy", "vehicle_velocity_x", "vehicle_velocity_y",
                    "vehicle_acceleration_x", "vehicle_acceleration_y", "vehicle_yaw")
PEDESTRIAN_CHANNELS = ("pedestrian_occupancy", "pedestrian_velocity_x", "pedestrian_velocity_y")
MAP_CHANNELS = ("crosswalk_occupancy", "crosswalk_availability", "lane_availability", "lane_direction",
                "lane_occupancy", "lane_priority", "lane_speed_limit", "road_polygons")
CHANNELS = VEHICLE_CHANNELS + PEDESTRIAN_CHANNELS + MAP_CHANNELS
SPEED_LIMIT_SCALE = 15.0  # m/s; the speed-limit channel holds max_velocity / 15
_BOX = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]]) * 0.5  # corner order of the official boxes


@dataclass(frozen=True)
class RasterConfig:
    """Raster geometry and content.

    Attributes:
        height_px: rows H.
        width_px: columns W.
        resolution_m: metres per pixel.
        history_steps: earlier past steps drawn for the dynamic channels (0 = the paper's 17 channels;
            at most 24).
        subpixel_bits: fixed-point fraction bits of vertices passed to OpenCV (its ``shift``); 0 rounds
            vertices to whole pixels as the official renderer does, more gives finer outlines that
            no longer match it.
    """

    height_px: int = 128
    width_px: int = 128
    resolution_m: float = 1.0
    history_steps: int = 0
    subpixel_bits: int = 0

    def __post_init__(self) -> None:
        problems = []
        if self.height_px < 1 or self.width_px < 1:
            problems.append(f"height_px and width_px must be >= 1; got {self.height_px} x {self.width_px}")
        if not self.resolution_m > 0:
            problems.append(f"resolution_m must be > 0; got {self.resolution_m}")
        if not 0 <= self.history_steps <= PAST_STEPS - 1:
            problems.append(f"history_steps must be in 0..{PAST_STEPS - 1}; got {self.history_steps}")
        if not 0 <= self.subpixel_bits <= 8:
            problems.append(f"subpixel_bits must be in 0..8; got {self.subpixel_bits}")
        if problems:
            raise ValueError("invalid RasterConfig: " + "; ".join(problems))

    @property
    def num_frames(self) -> int:
        """Frames of the dynamic channels: ``history_steps + 1``."""
        return self.history_steps + 1

    @property
    def num_channels(self) -> int:
        """C = 9 (history_steps + 1) + 8."""
        return (len(VEHICLE_CHANNELS) + len(PEDESTRIAN_CHANNELS)) * self.num_frames + len(MAP_CHANNELS)

    @property
    def shape(self) -> tuple[int, int, int]:
        """(C, H, W)."""
        return self.num_channels, self.height_px, self.width_px


def channel_names(config: RasterConfig) -> list[str]:
    """Names of the C channels in order; history frames carry a suffix such as ``@-3`` (past index)."""
    frames = [f"@{NOW - config.history_steps + k - PAST_STEPS}" for k in range(config.num_frames)]
    if config.history_steps == 0:
        frames = [""]
    names = [c + f for f in frames for c in VEHICLE_CHANNELS]
    names += [c + f for f in frames for c in PEDESTRIAN_CHANNELS]
    return names + list(MAP_CHANNELS)


def _boxes(position: np.ndarray, yaw: np.ndarray, dimensions: np.ndarray) -> np.ndarray:
    """(n, 4, 2) global corners of boxes of (length, width) ``dimensions`` rotated by ``yaw``."""
    local = _BOX[None] * dimensions[:, None, :]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = local[..., 0] * c - local[..., 1] * s
    y = local[..., 0] * s + local[..., 1] * c
    return np.stack([x, y], axis=-1) + position[:, None, :]


def _groups(values: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """(value, indices) per distinct value, in first-seen order (the official draw order)."""
    uniq, first, inverse = np.unique(values, return_index=True, return_inverse=True)
    return [(float(uniq[g]), np.flatnonzero(inverse == g)) for g in np.argsort(first, kind="stable")]


class SceneRenderer:
    """Everything about one scene that does not depend on the request, ready to draw any request.

    Build once per scene and call :meth:`render` for each of its requests.

    Args:
        arrays: the scene.
        config: raster geometry.
    """

    def __init__(self, arrays: SceneArrays, config: RasterConfig = RasterConfig()) -> None:
        self.config = config
        frames = range(NOW - config.history_steps, NOW + 1)
        self._vehicles = [self._frame(arrays.vehicles, f, ego=arrays.ego) for f in frames]
        self._pedestrians = [self._frame(arrays.pedestrians, f) for f in frames]

        lights_now = arrays.lights.row(NOW)
        cw_len = arrays.crosswalks.lengths()
        self._crosswalks = np.flatnonzero(cw_len > 0)
        cw_avail = crosswalk_availability(arrays, lights_now)[self._crosswalks]
        self._crosswalk_groups = _groups(cw_avail)

        lane_len = arrays.lanes.lengths()
        self._lanes = np.flatnonzero(lane_len >= 2)  # shorter lanes draw nothing in OpenCV
        self._lane_avail_groups = _groups(lane_availability(arrays.lane_sections, lights_now)[self._lanes])
        self._lane_priority = np.flatnonzero(arrays.lane_gives_way[self._lanes])
        self._lane_speed_groups = _groups(arrays.lane_max_velocity[self._lanes].astype(np.float64) / SPEED_LIMIT_SCALE)
        self._roads = np.flatnonzero(arrays.roads.lengths() > 0)

        # one array of every point a request transforms: box corners, crosswalks, lanes, roads
        parts = [f["corners"].reshape(-1, 2) for f in self._vehicles + self._pedestrians]
        parts += [arrays.crosswalks.values, arrays.lanes.values, arrays.roads.values]
        sizes = [p.shape[0] for p in parts]
        self._points = np.concatenate(parts, axis=0) if parts else np.zeros((0, 2))
        starts = np.concatenate([[0], np.cumsum(sizes)])
        n_dyn = len(self._vehicles) + len(self._pedestrians)
        self._box_slices = [slice(starts[i], starts[i + 1]) for i in range(n_dyn)]
        self._cw_offsets = arrays.crosswalks.offsets + starts[n_dyn]
        self._lane_offsets = arrays.lanes.offsets + starts[n_dyn + 1]
        self._road_offsets = arrays.roads.offsets + starts[n_dyn + 2]
        # segments of drawable lanes, in lane order: index of their first point
        seg = [np.arange(self._lane_offsets[i], self._lane_offsets[i + 1] - 1) for i in self._lanes]
        self._segments = np.concatenate(seg) if seg else np.zeros(0, dtype=np.int64)
        self._lane_segment_starts = np.concatenate([[0], np.cumsum(lane_len[self._lanes] - 1)[:-1]]).astype(np.int64)

    @staticmethod
    def _frame(tracks, step: int, ego=None) -> dict[str, np.ndarray]:
        rows = np.flatnonzero(tracks.valid[:, step])
        rows = rows[np.argsort(tracks.order[rows, step], kind="stable")]
        pos, vel = tracks.position[rows, step], tracks.velocity[rows, step]
        acc, yaw, dim = tracks.acceleration[rows, step], tracks.yaw[rows, step], tracks.dimensions[rows, step]
        if ego is not None and ego.valid[0, step]:  # the official renderer draws the ego last
            pos, vel = np.vstack([pos, ego.position[0, step]]), np.vstack([vel, ego.velocity[0, step]])
            acc, dim = np.vstack([acc, ego.acceleration[0, step]]), np.vstack([dim, ego.dimensions[0, step]])
            yaw = np.append(yaw, ego.yaw[0, step])
        return {"corners": _boxes(pos, yaw, dim), "velocity": vel, "acceleration": acc, "yaw": yaw}

    def to_pixels(self, points: np.ndarray, state: AgentState) -> np.ndarray:
        """Global points (n, 2) -> (n, 2) int32 fixed-point pixel coordinates (x = column, y = row)."""
        cfg = self.config
        c, s = np.cos(state.heading), np.sin(state.heading)
        d = points - state.position
        scale = (1 << cfg.subpixel_bits) / cfg.resolution_m
        px = np.empty_like(d)
        px[:, 0] = (c * d[:, 0] + s * d[:, 1]) * scale + (cfg.width_px / 2 - 0.5) * (1 << cfg.subpixel_bits)
        px[:, 1] = (-s * d[:, 0] + c * d[:, 1]) * scale + (cfg.height_px / 2 - 0.5) * (1 << cfg.subpixel_bits)
        return np.rint(px).astype(np.int32)  # rint rounds half to even

    def _in_view(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Bounding boxes (n, 2) min/max in fixed point that may touch the image (a pixel of margin)."""
        one = 1 << self.config.subpixel_bits
        limit = np.array([self.config.width_px, self.config.height_px]) * one
        return np.all((hi >= -one) & (lo <= limit), axis=-1)

    def render(self, state: AgentState, out: np.ndarray | None = None) -> np.ndarray:
        """Draw the raster of the request whose latest state is ``state``.

        Args:
            state: the agent's latest state (:func:`benchmark.data.requests.latest_state`).
            out: optional (C, H, W) float32 array to draw into (it is zeroed first).

        Returns:
            (C, H, W) float32 raster, C = ``config.num_channels``.
        """
        import cv2

        cfg = self.config
        if out is None:
            out = np.zeros(cfg.shape, dtype=np.float32)
        else:
            out[...] = 0.0
        shift, aa = cfg.subpixel_bits, cv2.LINE_AA
        px = self.to_pixels(self._points, state)
        label = np.zeros((cfg.height_px, cfg.width_px), dtype=np.int32)
        n_frames = cfg.num_frames
        ped0 = len(VEHICLE_CHANNELS) * n_frames
        for k, frame in enumerate(self._vehicles + self._pedestrians):
            corners = px[self._box_slices[k]].reshape(-1, 4, 2)
            if corners.shape[0] == 0:
                continue
            label[...] = 0
            for i in np.flatnonzero(self._in_view(corners.min(axis=1), corners.max(axis=1))):
                cv2.fillPoly(label, [corners[i]], int(i) + 1, lineType=aa, shift=shift)
            hit = label > 0
            if not hit.any():
                continue
            idx = label[hit] - 1
            vel = rotate_to_agent(frame["velocity"][idx], state.heading)
            if k < n_frames:
                dst = out[len(VEHICLE_CHANNELS) * k : len(VEHICLE_CHANNELS) * (k + 1)]
                acc = rotate_to_agent(frame["acceleration"][idx], state.heading)
                values = (1.0, vel[:, 0], vel[:, 1], acc[:, 0], acc[:, 1], frame["yaw"][idx])
            else:
                j = ped0 + len(PEDESTRIAN_CHANNELS) * (k - n_frames)
                dst = out[j : j + len(PEDESTRIAN_CHANNELS)]
                values = (1.0, vel[:, 0], vel[:, 1])
            for channel, value in zip(dst, values):
                channel[hit] = value

        m = out[cfg.num_channels - len(MAP_CHANNELS) :]
        crosswalks = [px[self._cw_offsets[i] : self._cw_offsets[i + 1]] for i in self._crosswalks]
        if crosswalks:
            cv2.fillPoly(m[0], crosswalks, 1.0, lineType=aa, shift=shift)
            for value, members in self._crosswalk_groups:
                cv2.fillPoly(m[1], [crosswalks[i] for i in members], value, lineType=aa, shift=shift)

        self._render_lanes(m[2:7], px, cv2, shift)
        roads = [px[self._road_offsets[i] : self._road_offsets[i + 1]] for i in self._roads]
        if roads:
            cv2.fillPoly(m[7], roads, 1.0, lineType=aa, shift=shift)
        return out

    def _render_lanes(self, m: np.ndarray, px: np.ndarray, cv2, shift: int) -> None:
        if self._lanes.size == 0:
            return
        offsets = self._lane_offsets
        a, b = px[self._segments], px[self._segments + 1]
        seg_visible = self._in_view(np.minimum(a, b), np.maximum(a, b))
        # a polyline is the union of its segments: it shows when one of them does
        visible = np.logical_or.reduceat(seg_visible, self._lane_segment_starts)
        if not visible.any():
            return
        lanes = [px[offsets[i] : offsets[i + 1]] if v else None for i, v in zip(self._lanes, visible)]
        aa = cv2.LINE_AA

        def draw(channel: np.ndarray, members, value: float) -> None:
            chosen = [lanes[i] for i in members if lanes[i] is not None]
            if chosen:
                cv2.polylines(channel, chosen, False, value, 1, aa, shift)

        for value, members in self._lane_avail_groups:
            draw(m[0], members, value)
        a, b = a[seg_visible], b[seg_visible]
        angle = np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0])
        line, channel = cv2.line, m[1]
        for x0, y0, x1, y1, value in zip(*a.T.tolist(), *b.T.tolist(), angle.tolist()):
            line(channel, (x0, y0), (x1, y1), value, 1, aa, shift)
        draw(m[2], range(len(lanes)), 1.0)
        draw(m[3], self._lane_priority, 1.0)
        for value, members in self._lane_speed_groups:
            draw(m[4], members, value)

    def agent_mask(self, state: AgentState) -> np.ndarray:
        """(H, W) bool footprint of the agent's own box (for pictures)."""
        import cv2

        corners = _boxes(state.position[None], np.array([state.yaw]), state.dimensions[None])[0]
        mask = np.zeros((self.config.height_px, self.config.width_px), dtype=np.uint8)
        cv2.fillPoly(mask, [self.to_pixels(corners, state)], 1, shift=self.config.subpixel_bits)
        return mask.astype(bool)


def render_request(arrays: SceneArrays, state: AgentState, config: RasterConfig = RasterConfig()) -> np.ndarray:
    """One raster (C, H, W) float32; for several requests of a scene build a :class:`SceneRenderer` once."""
    return SceneRenderer(arrays, config).render(state)
