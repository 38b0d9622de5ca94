"""The 17-channel agent-centred raster of the Shifts paper (App. E.1), drawn with OpenCV.

Channels (``CHANNELS``): 0 vehicle occupancy, 1-2 vehicle velocity and 3-4 acceleration (agent
frame), 5 vehicle yaw (the raw global yaw); 6 pedestrian occupancy, 7-8 pedestrian velocity;
9 crosswalk occupancy, 10 crosswalk availability; 11 lane availability, 12 lane direction, 13 lane
occupancy, 14 lane priority (lanes that give way), 15 lane speed limit (max_velocity / 15); 16 road
polygons. Vehicles (the ego last) and pedestrians are filled boxes rotated by their yaw, later boxes
over earlier ones; lanes are 1-pixel polylines; road polygons are one even-odd fill.

A point maps to ``pixel = round_half_even(p / resolution + size / 2 - 0.5)`` and lands at
``[channel, row = y, col = x]``; points, velocities and accelerations go through the official float32
arithmetic (:mod:`benchmark.data.float32_frame`), so boxes near a pixel edge and vector values are
those of the official rasters bit for bit. The official renderer asks OpenCV for ``LINE_AA``; OpenCV draws
anti-aliased only into 8-bit images and falls back to 8-connected drawing for the float32 maps, so
the official rasters have hard edges. This module passes the same flags with integer vertices and
reproduces them pixel for pixel; it only batches the work differently: one transform of all scene
points per request; boxes drawn once into a label image whose labels then fill all dynamic
channels; lane segments rasterised together by :mod:`benchmark.data.lines` (OpenCV's own line rule)
and each lane channel filled keeping, per pixel, the segment OpenCV would have drawn last; objects
that cannot reach the image skipped; per-scene light states computed once.

With ``history_steps = h`` the dynamic channels are drawn for the ``h`` earlier past steps too
(0.2 s apart), in the official layout for a track renderer group of ``h + 1`` steps followed by a
road-graph group of one step: vehicle groups oldest first (6 channels each), then pedestrian
groups oldest first (3 each), then the 8 map channels at the prediction time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.data import float32_frame
from benchmark.data.arrays import NOW, PAST_STEPS, SceneArrays
from benchmark.data.lights import crosswalk_availability, lane_availability
from benchmark.data.lines import line8_pixels
from benchmark.data.requests import AgentState, Request

VEHICLE_CHANNELS = ("vehicle_occupancy", "vehicle_velocity_x", "vehicle_velocity_y",
                    "vehicle_acceleration_x", "vehicle_acceleration_y", "vehicle_yaw")
PEDESTRIAN_CHANNELS = ("pedestrian_occupancy", "pedestrian_velocity_x", "pedestrian_velocity_y")
MAP_CHANNELS = ("crosswalk_occupancy", "crosswalk_availability", "lane_availability", "lane_direction",
                "lane_occupancy", "lane_priority", "lane_speed_limit", "road_polygons")
CHANNELS = VEHICLE_CHANNELS + PEDESTRIAN_CHANNELS + MAP_CHANNELS
SPEED_LIMIT_SCALE = 15.0  # m/s; the speed-limit channel holds max_velocity / 15
RENDERER_VERSION = 2  # raised whenever a raster's content changes: cached rasters of another are redrawn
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
    """

    height_px: int = 128
    width_px: int = 128
    resolution_m: float = 1.0
    history_steps: int = 0

    def __post_init__(self) -> None:
        problems = []
        if self.height_px < 1 or self.width_px < 1:
            problems.append(f"height_px and width_px must be >= 1; got {self.height_px} x {self.width_px}")
        if not self.resolution_m > 0:
            problems.append(f"resolution_m must be > 0; got {self.resolution_m}")
        if not 0 <= self.history_steps <= PAST_STEPS - 1:
            problems.append(f"history_steps must be in 0..{PAST_STEPS - 1}; got {self.history_steps}")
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


def _first_seen_rank(values: np.ndarray) -> np.ndarray:
    """(n,) int64: for each entry, the rank of its value among the distinct values in first-seen order."""
    _, first, inverse = np.unique(values, return_index=True, return_inverse=True)
    rank = np.empty(first.shape[0], dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.shape[0])
    return rank[inverse.reshape(-1)]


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
        self._pedestrians = [self._frame(arrays.pedestrians, f, ego=None) for f in frames]

        lights_now = arrays.lights.row(NOW)
        cw_len = arrays.crosswalks.lengths()
        self._crosswalks = np.flatnonzero(cw_len > 0)
        cw_avail = crosswalk_availability(arrays, lights_now)[self._crosswalks]
        self._crosswalk_groups = _groups(cw_avail)

        lane_len = arrays.lanes.lengths()
        self._lanes = np.flatnonzero(lane_len >= 2)  # shorter lanes draw nothing in OpenCV
        # the official renderer draws lanes grouped by value, groups in first-seen order
        self._lane_avail = lane_availability(arrays.lane_sections, lights_now)[self._lanes]
        self._lane_avail_rank = _first_seen_rank(self._lane_avail)
        self._lane_speed = arrays.lane_max_velocity[self._lanes].astype(np.float64) / SPEED_LIMIT_SCALE
        self._lane_speed_rank = _first_seen_rank(self._lane_speed)
        self._lane_gives_way = arrays.lane_gives_way[self._lanes]
        self._roads = np.flatnonzero(arrays.roads.lengths() > 0)

        # one array of every point a request transforms: box corners, crosswalks, lanes, roads
        parts = [f["corners"].reshape(-1, 2) for f in self._vehicles + self._pedestrians]
        parts += [arrays.crosswalks.values, arrays.lanes.values, arrays.roads.values]
        sizes = [p.shape[0] for p in parts]
        points = np.concatenate(parts, axis=0) if parts else np.zeros((0, 2))
        self._points = points.astype(np.float32)  # as the official renderer reads them
        starts = np.concatenate([[0], np.cumsum(sizes)])
        n_dyn = len(self._vehicles) + len(self._pedestrians)
        self._box_slices = [slice(starts[i], starts[i + 1]) for i in range(n_dyn)]
        self._cw_offsets = arrays.crosswalks.offsets + starts[n_dyn]
        self._lane_offsets = arrays.lanes.offsets + starts[n_dyn + 1]
        self._road_offsets = arrays.roads.offsets + starts[n_dyn + 2]
        # segments of drawable lanes, in lane order: index of their first point
        counts = lane_len[self._lanes] - 1
        first_segment = np.cumsum(counts) - counts
        self._segments = (np.repeat(self._lane_offsets[self._lanes] - first_segment, counts)
                          + np.arange(int(counts.sum()), dtype=np.int64))
        self._segment_lane = np.repeat(np.arange(self._lanes.shape[0]), counts)
        # a circle around each segment, to skip far segments before rasterising (exact: the circle
        # test only drops segments that cannot reach the image)
        a, b = points[self._segments], points[self._segments + 1]
        self._segment_mid = (a + b) / 2
        half_diagonal_m = config.resolution_m * (np.hypot(config.height_px, config.width_px) / 2 + 2)
        self._segment_reach = np.hypot(*(b - a).T) / 2 + half_diagonal_m

    @staticmethod
    def _frame(tracks, step: int, ego) -> dict[str, np.ndarray]:
        """Boxes of one step in draw order and their channel values, global frame: vehicles (with the
        ego) carry (1, vx, vy, ax, ay, yaw), pedestrians (``ego`` None) (1, vx, vy)."""
        rows = np.flatnonzero(tracks.valid[:, step])
        rows = rows[np.argsort(tracks.order[rows, step], kind="stable")]
        pos, vel = tracks.position[rows, step], tracks.velocity[rows, step]
        acc, yaw, dim = tracks.acceleration[rows, step], tracks.yaw[rows, step], tracks.dimensions[rows, step]
        if ego is not None and ego.valid[0, step]:  # the official renderer draws the ego last
            pos, vel = np.vstack([pos, ego.position[0, step]]), np.vstack([vel, ego.velocity[0, step]])
            acc, dim = np.vstack([acc, ego.acceleration[0, step]]), np.vstack([dim, ego.dimensions[0, step]])
            yaw = np.append(yaw, ego.yaw[0, step])
        ones = np.ones((pos.shape[0], 1))
        values = np.hstack([ones, vel] if ego is None else [ones, vel, acc, yaw[:, None]])
        return {"corners": _boxes(pos, yaw, dim), "values": values}

    def to_pixels(self, points: np.ndarray, state: AgentState) -> np.ndarray:
        """Global points (n, 2) -> (n, 2) int32 pixel coordinates (x = column, y = row), rounded from
        float32 as the official renderer does (:mod:`benchmark.data.float32_frame`)."""
        cfg = self.config
        frame = float32_frame.frame_matrix(state.position, state.heading)
        matrix = float32_frame.raster_matrix(frame, cfg.resolution_m, cfg.width_px, cfg.height_px)
        return float32_frame.to_pixels(matrix, np.asarray(points, dtype=np.float32))

    def _in_view(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Bounding boxes (n, 2) min/max in pixels that may touch the image (a pixel of margin)."""
        limit = np.array([self.config.width_px, self.config.height_px])
        return np.all((hi >= -1) & (lo <= limit), axis=-1)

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
        aa = cv2.LINE_AA
        agent_frame = float32_frame.frame_matrix(state.position, state.heading)
        px = self.to_pixels(self._points, state)
        label = np.zeros((cfg.height_px, cfg.width_px), dtype=np.int32)
        n_frames = cfg.num_frames
        ped0 = len(VEHICLE_CHANNELS) * n_frames
        for k, frame in enumerate(self._vehicles + self._pedestrians):
            corners = px[self._box_slices[k]].reshape(-1, 4, 2)
            if corners.shape[0] == 0:
                continue
            label.fill(0)
            for i in np.flatnonzero(self._in_view(corners.min(axis=1), corners.max(axis=1))):
                cv2.fillPoly(label, [corners[i]], int(i) + 1, lineType=aa)
            flat = np.flatnonzero(label)
            if flat.size == 0:
                continue
            # one value row per box (agent-frame velocity and acceleration), then gathered per pixel
            table = frame["values"].copy()  # (n, 6) or (n, 3)
            table[:, 1:3] = float32_frame.to_agent_vectors(agent_frame, table[:, 1:3])
            if k < n_frames:
                table[:, 3:5] = float32_frame.to_agent_vectors(agent_frame, table[:, 3:5])
                j = len(VEHICLE_CHANNELS) * k
            else:
                j = ped0 + len(PEDESTRIAN_CHANNELS) * (k - n_frames)
            dst = out[j : j + table.shape[1]].reshape(table.shape[1], -1)
            dst[:, flat] = table[label.reshape(-1)[flat] - 1].T

        m = out[cfg.num_channels - len(MAP_CHANNELS) :]
        crosswalks = [px[self._cw_offsets[i] : self._cw_offsets[i + 1]] for i in self._crosswalks]
        if crosswalks:
            cv2.fillPoly(m[0], crosswalks, 1.0, lineType=aa)
            for value, members in self._crosswalk_groups:
                cv2.fillPoly(m[1], [crosswalks[i] for i in members], value, lineType=aa)

        self._render_lanes(m[2:7], px, state.position)
        roads = [px[self._road_offsets[i] : self._road_offsets[i + 1]] for i in self._roads]
        if roads:
            cv2.fillPoly(m[7], roads, 1.0, lineType=aa)
        return out

    def _render_lanes(self, m: np.ndarray, px: np.ndarray, position: np.ndarray) -> None:
        """Lane channels 11..15 from one rasterisation of every lane segment (see :mod:`lines`)."""
        near = np.flatnonzero(np.sum((self._segment_mid - position) ** 2, axis=1) <= self._segment_reach**2)
        if near.size == 0:
            return
        first = self._segments[near]
        pixels, x, y = line8_pixels(px[first], px[first + 1], self.config.width_px, self.config.height_px)
        if pixels.size == 0:
            return
        segment = near[pixels]  # drawing order = global segment order
        flat = y * self.config.width_px + x
        # OpenCV draws in order and later lines overwrite: per pixel, keep the entry drawn last. The
        # entries of one pixel, in drawing order: a stable sort by pixel (a radix sort for 16-bit keys)
        key = flat.astype(np.uint16) if self.config.width_px * self.config.height_px <= 1 << 16 else flat
        by_pixel = np.argsort(key, kind="stable")
        f = flat[by_pixel]
        first_entry = np.empty(f.shape[0], dtype=bool)
        first_entry[0], first_entry[1:] = True, f[1:] != f[:-1]
        starts = np.flatnonzero(first_entry)
        last_entry = np.append(starts[1:] - 1, f.shape[0] - 1)
        pix = f[starts]
        drawn = segment[by_pixel]  # non-decreasing within each pixel's run
        n_seg = self._segments.shape[0]

        def grouped_last(rank: np.ndarray, values: np.ndarray) -> np.ndarray:
            # lanes are drawn grouped by value (groups in first-seen order): the last entry of a pixel
            # is its largest (group rank, segment)
            best = np.maximum.reduceat(rank[self._segment_lane[drawn]] * n_seg + drawn, starts) % n_seg
            return values[self._segment_lane[best]]

        m[0].reshape(-1)[pix] = grouped_last(self._lane_avail_rank, self._lane_avail)
        d = px[first + 1] - px[first]
        angle = np.arctan2(d[:, 1], d[:, 0])  # (near,) angle of each segment's pixel end points
        m[1].reshape(-1)[pix] = angle[pixels[by_pixel[last_entry]]]
        m[2].reshape(-1)[pix] = 1.0
        m[3].reshape(-1)[flat[self._lane_gives_way[self._segment_lane[segment]]]] = 1.0
        m[4].reshape(-1)[pix] = grouped_last(self._lane_speed_rank, self._lane_speed)

    def agent_mask(self, state: AgentState) -> np.ndarray:
        """(H, W) bool footprint of the agent's own box (for pictures)."""
        import cv2

        corners = _boxes(state.position[None], np.array([state.yaw]), state.dimensions[None])[0]
        mask = np.zeros((self.config.height_px, self.config.width_px), dtype=np.uint8)
        cv2.fillPoly(mask, [self.to_pixels(corners, state)], 1)
        return mask.astype(bool)


def render_request(
    arrays: SceneArrays, request: Request | AgentState, config: RasterConfig = RasterConfig()
) -> np.ndarray:
    """One raster (C, H, W) float32 of a request (or of a latest state); for several requests of a
    scene build a :class:`SceneRenderer` once instead."""
    return SceneRenderer(arrays, config).render(request.state if isinstance(request, Request) else request)
