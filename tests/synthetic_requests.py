"""A small synthetic request dataset with exactly the item contract of the data layer.

It stands in for ``benchmark.data.torch_dataset.RequestDataset`` in tests and speed benchmarks (arrays
as torch tensors, like its items, so that its ``collate`` applies): every item is generated from
``(seed, index)`` alone, so the dataset is deterministic, needs no files and costs no memory. Agents
follow a unicycle with constant acceleration and yaw rate; the raster shows the agent's past positions
(channel 0), the lane the future follows (channel 1) and a few other vehicles (channel 2), so that a
model can learn something from it. Shifted (``is_ood``) requests drive faster and turn harder.
"""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np
import torch

from baselines.kinematics import HISTORY_STEPS, HORIZON_STEPS, STEP_S, unicycle_positions


class SyntheticRequests:
    """A deterministic in-memory map-style dataset of prediction requests.

    Args:
        n: number of requests.
        seed: everything is a function of ``(seed, index)``.
        channels: raster channels C (17 like Shifts).
        raster_size: raster height and width H = W in pixels at 1 m/px, agent at the centre heading +x.
        ood_fraction: share of shifted requests (faster, sharper turns).
        scene_prefix: scene ids are ``f"{scene_prefix}-{index // 4}"`` (four agents per scene).
    """

    def __init__(self, n: int, seed: int = 0, channels: int = 17, raster_size: int = 128,
                 ood_fraction: float = 0.0, scene_prefix: str = "synthetic") -> None:
        self.n, self.seed, self.channels, self.raster_size = n, seed, channels, raster_size
        self.ood_fraction, self.scene_prefix = ood_fraction, scene_prefix
        self._salt = zlib.crc32(scene_prefix.encode())

    def __len__(self) -> int:
        return self.n

    @property
    def fingerprint(self) -> str:
        """Identifies the generated data, for matching checkpoints to the data they were trained on."""
        return (f"synthetic:{self.n}:{self.seed}:{self.channels}:{self.raster_size}:{self.ood_fraction}:"
                f"{self.scene_prefix}")

    def __getitem__(self, index: int) -> dict[str, Any]:
        if not 0 <= index < self.n:
            raise IndexError(f"request index {index} out of range for {self.n} synthetic requests")
        rng = np.random.default_rng([self.seed, self._salt, index])
        is_ood = bool(rng.random() < self.ood_fraction)
        speed = rng.uniform(8.0, 20.0) if is_ood else rng.uniform(0.0, 12.0)
        accel = rng.normal(0.0, 1.0)
        yaw_rate = rng.normal(0.0, 0.25 if is_ood else 0.08)
        future_t = np.arange(1, HORIZON_STEPS + 1) * STEP_S
        past_t = -np.arange(HISTORY_STEPS - 1, 0, -1) * STEP_S  # -4.8 .. -0.2, oldest first
        future = unicycle_positions(np.array(speed), np.array(accel), np.array(yaw_rate), future_t)
        past = unicycle_positions(np.array(speed), np.array(accel), np.array(yaw_rate), past_t[::-1])[::-1]
        history = np.concatenate([past, np.zeros((1, 2))]).astype(np.float32)
        history_mask = np.ones(HISTORY_STEPS, dtype=bool)
        history_mask[: rng.integers(0, 4)] = False  # a track seen for less than 5 s
        history[~history_mask] = 0.0
        ground_truth = (future + rng.normal(0.0, 0.1, future.shape)).astype(np.float32)
        arrays = {
            "raster": self._raster(rng, history[history_mask], future),
            "ground_truth": ground_truth,
            "history": history,
            "history_mask": history_mask,
            "velocity": np.array([speed, 0.0], dtype=np.float32),
            "acceleration": np.array([accel, speed * yaw_rate], dtype=np.float32),
        }
        return {**{k: torch.from_numpy(v) for k, v in arrays.items()}, "has_ground_truth": True,
                "scene_id": f"{self.scene_prefix}-{index // 4}", "track_id": int(index), "is_ood": is_ood}

    def _raster(self, rng: np.random.Generator, history: np.ndarray, future: np.ndarray) -> np.ndarray:
        size = self.raster_size
        raster = np.zeros((self.channels, size, size), dtype=np.float32)
        lane = np.concatenate([history, future])
        layers = [(history, np.linspace(0.3, 1.0, len(history))), (lane, np.ones(len(lane)))]
        for channel, (points, values) in enumerate(layers[: self.channels]):
            col = np.round(size / 2 + points[:, 0]).astype(int)
            row = np.round(size / 2 - points[:, 1]).astype(int)
            inside = (col >= 0) & (col < size) & (row >= 0) & (row < size)
            raster[channel, row[inside], col[inside]] = values[inside]
        if self.channels > 2:
            for _ in range(rng.integers(0, 4)):  # other vehicles: 4 x 2 m boxes
                r, c = rng.integers(0, size - 2), rng.integers(0, size - 4)
                raster[2, r : r + 2, c : c + 4] = 1.0
        return raster
