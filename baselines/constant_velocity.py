"""Constant-velocity baseline: kinematic hypotheses from the current velocity, no training.

Mode k rolls the agent out as a unicycle from its current velocity with a constant tangential
acceleration ``accelerations_mps2[k]`` and yaw rate ``yaw_rates_radps[k]`` (speed never below 0);
its weight is the fixed prior ``prior_weights[k]`` (normalised). The uncertainty is the distance in
metres the final position could be off by, from the speed and the recent acceleration:

    U = speed_spread * |v| * horizon_s + 1/2 * |a| * horizon_s^2

i.e. a relative speed error ``speed_spread`` kept for the whole horizon plus the drift the current
acceleration would add; a stopped, steady agent has U = 0. Works on numpy arrays or torch tensors.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.prediction import Prediction
from baselines.registry import BaselineSpec
from baselines.kinematics import HORIZON_STEPS, STEP_S, unicycle_positions
from benchmark.errors import BenchmarkError


@dataclass(frozen=True)
class ConstantVelocityConfig:
    """Hypotheses of the constant-velocity baseline; the three tuples have one entry per mode."""

    # keep speed, brake, speed up, turn left, turn right: the common manoeuvres in 5 s
    accelerations_mps2: tuple[float, ...] = (0.0, -2.0, 1.0, 0.0, 0.0)
    yaw_rates_radps: tuple[float, ...] = (0.0, 0.0, 0.0, 0.15, -0.15)
    # most agents keep going; normalised to sum 1
    prior_weights: tuple[float, ...] = (0.5, 0.15, 0.15, 0.1, 0.1)
    speed_spread: float = 0.1  # relative speed error assumed over the horizon, for U
    horizon_s: float = HORIZON_STEPS * STEP_S

    def __post_init__(self) -> None:
        k = len(self.accelerations_mps2)
        if not (len(self.yaw_rates_radps) == len(self.prior_weights) == k) or k == 0:
            raise BenchmarkError(
                "constant_velocity needs as many yaw rates and prior weights as accelerations (at least one); "
                f"got {k} accelerations, {len(self.yaw_rates_radps)} yaw rates, {len(self.prior_weights)} weights"
            )
        if min(self.prior_weights) < 0 or sum(self.prior_weights) <= 0:
            raise BenchmarkError(
                f"constant_velocity prior weights must be >= 0 with a positive sum; got {self.prior_weights}"
            )


class ConstantVelocity:
    """Predictor of the constant-velocity baseline.

    Args:
        config: the hypotheses and the U formula's constants.
    """

    def __init__(self, config: ConstantVelocityConfig) -> None:
        self.config = config
        prior = np.asarray(config.prior_weights, dtype=np.float64)
        self.weights = (prior / prior.sum()).astype(np.float32)  # (K,)

    def predict(self, batch: Mapping[str, Any]) -> Prediction:
        """Roll out every hypothesis for every request.

        Args:
            batch: collated items; uses ``velocity`` (B, 2) m/s and ``acceleration`` (B, 2) m/s^2.

        Returns:
            trajectories (B, K, 25, 2), weights (B, K), uncertainty (B,).
        """
        cfg = self.config
        velocity = _numpy(batch["velocity"]).astype(np.float64)  # (B, 2)
        acceleration = _numpy(batch["acceleration"]).astype(np.float64)
        speed = np.linalg.norm(velocity, axis=-1)  # (B,)
        heading = np.arctan2(velocity[:, 1], velocity[:, 0])
        k = len(cfg.accelerations_mps2)
        times = np.arange(1, HORIZON_STEPS + 1) * STEP_S
        local = unicycle_positions(
            np.repeat(speed[:, None], k, axis=1),
            np.broadcast_to(np.asarray(cfg.accelerations_mps2), (len(speed), k)),
            np.broadcast_to(np.asarray(cfg.yaw_rates_radps), (len(speed), k)),
            times,
        )  # (B, K, T, 2), heading +x
        cos, sin = np.cos(heading)[:, None, None], np.sin(heading)[:, None, None]
        trajectories = np.stack([cos * local[..., 0] - sin * local[..., 1],
                                 sin * local[..., 0] + cos * local[..., 1]], axis=-1)
        uncertainty = (cfg.speed_spread * speed * cfg.horizon_s
                       + 0.5 * np.linalg.norm(acceleration, axis=-1) * cfg.horizon_s**2)
        return Prediction(trajectories.astype(np.float32), np.tile(self.weights, (len(speed), 1)),
                          uncertainty.astype(np.float32))


def _numpy(x: Any) -> np.ndarray:
    return x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)


SPEC = BaselineSpec(
    name="constant_velocity",
    description="kinematic roll-outs of the current velocity (5 accelerations, yaw rates); U from speed, acceleration",
    config_cls=ConstantVelocityConfig,
    presets={
        "default": ConstantVelocityConfig(),
        "single": ConstantVelocityConfig((0.0,), (0.0,), (1.0,)),  # one straight constant-speed mode
    },
    default_preset="default",
    factory=lambda config, seed: ConstantVelocity(config),
    trains=False,
    needs_raster=False,
)
