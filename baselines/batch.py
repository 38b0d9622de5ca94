"""From a collated batch of the request item contract to model inputs, and per-request noise.

The noise the ViT decoder takes is a pure function of ``(salt, scene_id, track_id)``: a request gets
the same noise whatever batch, rank or order it comes in, so predictions are reproducible and a
distributed run sees exactly the noise of a single-process run.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import torch

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


class ModelInputs(NamedTuple):
    """What a learned baseline's ``forward`` takes.

    Attributes:
        raster: (B, C, H, W) float32.
        kinematics: (B, 4) float32: velocity (m/s) and acceleration (m/s^2), agent frame.
        noise: (B, K, D) float32 N(0, 1) noise, or None for models without noise (D = 0).
    """

    raster: torch.Tensor
    kinematics: torch.Tensor
    noise: torch.Tensor | None


class ModelOutput(NamedTuple):
    """What a learned baseline's ``forward`` returns.

    Attributes:
        trajectories: (B, K, T, 2) modes, metres in the agent frame.
        logits: (B, K) unnormalised mode confidences (weights are their softmax).
        uncertainty: (B,) predicted U, trained towards the request's cNLL.
    """

    trajectories: torch.Tensor
    logits: torch.Tensor
    uncertainty: torch.Tensor


def model_inputs(batch: Mapping[str, Any], device: torch.device | str, noise_shape: tuple[int, int] | None,
                 salt: Sequence[int]) -> ModelInputs:
    """Move a collated batch to ``device`` and draw its keyed noise.

    Args:
        batch: collated items (``raster``, ``velocity``, ``acceleration``, ``scene_id``, ``track_id``).
        device: where the model runs.
        noise_shape: ``(K, D)`` noise per request, or None.
        salt: non-negative ints mixed into the noise key (seed, epoch, ...).
    """
    raster = torch.as_tensor(batch["raster"], dtype=torch.float32)
    kinematics = torch.cat([torch.as_tensor(batch["velocity"], dtype=torch.float32),
                            torch.as_tensor(batch["acceleration"], dtype=torch.float32)], dim=-1)
    noise = None
    if noise_shape is not None:
        values = request_noise(batch["scene_id"], batch["track_id"], salt, noise_shape[0] * noise_shape[1])
        noise = torch.from_numpy(values).view(-1, *noise_shape).to(device)
    return ModelInputs(raster.to(device, non_blocking=True), kinematics.to(device), noise)


def request_noise(scene_ids: Sequence[str], track_ids: Any, salt: Sequence[int], size: int) -> np.ndarray:
    """Standard normal noise keyed by request: the same key always gives the same numbers.

    Each request's key mixes ``salt``, CRC-32 of ``scene_id`` and ``track_id`` through splitmix64;
    uniforms are splitmix64 of ``key + j * golden``, turned into normals by Box-Muller.

    Args:
        scene_ids: (B,) scene ids.
        track_ids: (B,) ints (list, array or tensor).
        salt: non-negative ints, e.g. ``(seed, epoch)``.
        size: normals per request.

    Returns:
        (B, size) float32.
    """
    half = (size + 1) // 2
    uniform = request_uniforms(scene_ids, track_ids, salt, 2 * half)
    u1, u2 = 1.0 - uniform[:, :half], uniform[:, half:]  # u1 in (0, 1]
    radius = np.sqrt(-2.0 * np.log(u1))
    normal = np.concatenate([radius * np.cos(2 * np.pi * u2), radius * np.sin(2 * np.pi * u2)], axis=1)
    return normal[:, :size].astype(np.float32)


def request_uniforms(scene_ids: Sequence[str], track_ids: Any, salt: Sequence[int], size: int) -> np.ndarray:
    """Uniforms in [0, 1) keyed by request, the stream :func:`request_noise` turns into normals.

    Returns:
        (B, size) float64.
    """
    tracks = np.asarray(track_ids.cpu() if isinstance(track_ids, torch.Tensor) else track_ids, dtype=np.int64)
    scenes = np.array([zlib.crc32(str(s).encode()) for s in scene_ids], dtype=np.uint64)
    with np.errstate(over="ignore"):
        key = np.zeros(len(scenes), dtype=np.uint64)
        for part in [*(np.uint64(int(s) % 2**64) for s in salt), scenes, tracks.astype(np.uint64)]:
            key = _splitmix64(key ^ part)
        counters = key[:, None] + _GOLDEN * np.arange(1, size + 1, dtype=np.uint64)  # (B, size)
        bits = _splitmix64(counters)
    return (bits >> np.uint64(11)).astype(np.float64) * 2.0**-53


def _splitmix64(x: np.ndarray) -> np.ndarray:
    x = x + _GOLDEN
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))
