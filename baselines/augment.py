"""Raster augmentation for the learned baselines: small rotations and mirroring of the agent frame.

Each request of a training batch gets its own transform ``T = S R(-a)`` of the agent frame: a
rotation of the frame by ``a`` (uniform in ``[-max_rotation_deg, max_rotation_deg]``), then, with
probability one half when mirroring is on, the mirror ``S = diag(1, -1)`` (left and right swap). The
draws are keyed by ``(salt, scene_id, track_id)`` (:func:`baselines.batch.request_uniforms`), so a
request gets the same transform whatever batch, rank or order it comes in, and a resumed run sees
the transforms of an uninterrupted one.

Everything in the agent frame moves alike:
- the future (``ground_truth``), ``history``, ``velocity`` and ``acceleration``: ``p -> T p``;
- the raster: every pixel is resampled (nearest neighbour, zeros outside) from ``T^-1`` of its
  position, about the agent's pixel at the image centre; the vector channels (vehicle velocity and
  acceleration, pedestrian velocity, agent frame) are rotated by ``T``; the lane direction (an
  agent-frame angle) becomes the angle of ``T`` applied to its unit vector, where there is a lane;
  the vehicle yaw channel (the global yaw) is negated under the mirror, which is the world mirrored
  about the global x-axis through the agent, a world whose agent-frame view is exactly the mirrored
  view, and left alone by the rotation, which turns the view and not the world.
A rotated raster is an approximation of the raster the renderer would draw in the rotated frame
(pixels are resampled, not redrawn); a mirrored raster without rotation is exact up to ties in the
pixel rounding.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from baselines.batch import request_uniforms
from benchmark.data.render import MAP_CHANNELS, PEDESTRIAN_CHANNELS, VEHICLE_CHANNELS
from benchmark.errors import BenchmarkError

_POINT_KEYS = ("ground_truth", "history", "velocity", "acceleration")
_AUGMENT_SALT = 0xA06  # separates the augmentation stream from the decoder noise of the same epoch


@dataclass(frozen=True)
class AugmentConfig:
    """Training-time raster augmentation (off by default).

    Attributes:
        max_rotation_deg: the frame turns by a uniform angle in ``[-max, max]`` degrees (0: no rotation).
        mirror: mirror left and right with probability one half.
    """

    max_rotation_deg: float = 0.0
    mirror: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.max_rotation_deg <= 180.0:
            raise BenchmarkError(f"max_rotation_deg must be in [0, 180]; got {self.max_rotation_deg}")

    @property
    def enabled(self) -> bool:
        """Whether the config changes anything."""
        return self.max_rotation_deg > 0.0 or self.mirror


def draw_transforms(config: AugmentConfig, scene_ids: Sequence[str], track_ids: Any,
                    salt: Sequence[int]) -> torch.Tensor:
    """(B, 2, 2) float64 the agent-frame transform ``T`` of each request (identity when off)."""
    u = request_uniforms(scene_ids, track_ids, (*salt, _AUGMENT_SALT), 2)
    angle = (2.0 * u[:, 0] - 1.0) * math.radians(config.max_rotation_deg)
    flip = np.where((u[:, 1] < 0.5) & config.mirror, -1.0, 1.0)
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)  # R(-angle)
    return torch.from_numpy(rotation * np.stack([np.ones_like(flip), flip], -1)[:, :, None])


def _channel_roles(num_channels: int) -> tuple[list[tuple[int, int]], list[int], int]:
    """(x, y) index pairs of the vector channels, the yaw channels and the lane direction channel of
    a raster with ``num_channels`` channels (17 = the paper's; 9 per extra history frame)."""
    frames, rest = divmod(num_channels - len(MAP_CHANNELS), len(VEHICLE_CHANNELS) + len(PEDESTRIAN_CHANNELS))
    if rest or frames < 1:
        raise BenchmarkError(f"a raster of {num_channels} channels is not the benchmark's layout (9 per frame + 8)")
    pairs, yaws = [], []
    for f in range(frames):
        v = f * len(VEHICLE_CHANNELS)
        pairs += [(v + 1, v + 2), (v + 3, v + 4)]
        yaws.append(v + VEHICLE_CHANNELS.index("vehicle_yaw"))
    p0 = frames * len(VEHICLE_CHANNELS)
    pairs += [(p0 + f * len(PEDESTRIAN_CHANNELS) + 1, p0 + f * len(PEDESTRIAN_CHANNELS) + 2) for f in range(frames)]
    m0 = num_channels - len(MAP_CHANNELS)
    return pairs, yaws, m0 + MAP_CHANNELS.index("lane_direction")


def augment_raster(raster: torch.Tensor, transform: torch.Tensor) -> torch.Tensor:
    """(B, C, H, W) rasters seen in the frames ``transform`` (B, 2, 2) gives (see the module docstring)."""
    b, c, h, w = raster.shape
    pairs, yaws, lane_dir = _channel_roles(c)
    lane_occ = lane_dir + 1  # lane occupancy follows lane direction in MAP_CHANNELS
    inverse = torch.linalg.inv(transform)
    # agent-frame metres -> grid_sample's normalised coordinates: x / (W/2), y / (H/2) up to one resolution
    scale = torch.tensor([2.0 / w, 2.0 / h], dtype=torch.float64)
    theta = torch.zeros(b, 2, 3, dtype=torch.float64)
    theta[:, :, :2] = scale[:, None] * inverse / scale[None, :]
    grid = F.affine_grid(theta.to(raster.dtype), [b, c, h, w], align_corners=False)
    out = F.grid_sample(raster, grid, mode="nearest", padding_mode="zeros", align_corners=False)
    t = transform.to(raster.dtype)[:, :, :, None, None]  # (B, 2, 2, 1, 1)
    for x, y in pairs:
        vx, vy = out[:, x].clone(), out[:, y].clone()
        out[:, x] = t[:, 0, 0] * vx + t[:, 0, 1] * vy
        out[:, y] = t[:, 1, 0] * vx + t[:, 1, 1] * vy
    mirrored = (torch.linalg.det(transform) < 0).to(raster.dtype)[:, None, None]
    for k in yaws:
        out[:, k] = out[:, k] * (1.0 - 2.0 * mirrored)
    a = out[:, lane_dir]
    ca, sa = torch.cos(a), torch.sin(a)
    turned = torch.atan2(t[:, 1, 0] * ca + t[:, 1, 1] * sa, t[:, 0, 0] * ca + t[:, 0, 1] * sa)
    turned = torch.where(turned <= -math.pi + 1e-6, turned + 2 * math.pi, turned)  # the renderer's (-pi, pi]
    out[:, lane_dir] = torch.where(out[:, lane_occ] > 0, turned, a)
    return out


def augment_batch(batch: Mapping[str, Any], config: AugmentConfig, salt: Sequence[int]) -> dict[str, Any]:
    """A collated training batch with every request seen in its own augmented frame.

    Args:
        batch: collated items (``raster``, ``ground_truth``, ``history``, ``velocity``,
            ``acceleration``, ``scene_id``, ``track_id``; other keys pass through).
        config: what to draw.
        salt: non-negative ints keying the draws, e.g. ``(seed, epoch)``.

    Returns:
        A new dict; the input batch is not changed. Zeros (a missing future, padded history) stay zero.
    """
    if not config.enabled:
        return dict(batch)
    transform = draw_transforms(config, batch["scene_id"], batch["track_id"], salt)
    out = dict(batch)
    for key in _POINT_KEYS:
        points = torch.as_tensor(batch[key])
        moved = torch.einsum("bij,b...j->b...i", transform.to(points.dtype), points)
        out[key] = moved
    if "raster" in batch:
        out["raster"] = augment_raster(torch.as_tensor(batch["raster"]), transform)
    return out


__all__ = ["AugmentConfig", "augment_batch", "augment_raster", "draw_transforms"]
