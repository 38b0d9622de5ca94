"""Unicycle kinematics shared by the constant-velocity baseline and the synthetic dataset."""

from __future__ import annotations

import numpy as np

HORIZON_STEPS = 25  # T: future steps at 5 Hz
HISTORY_STEPS = 25  # past positions per request, oldest first, the last at t = 0
STEP_S = 0.2  # seconds between positions
_SUBSTEPS = 4  # integration substeps per 0.2 s step


def unicycle_positions(speed_mps: np.ndarray, accel_mps2: np.ndarray, yaw_rate_radps: np.ndarray,
                       times_s: np.ndarray) -> np.ndarray:
    """Positions of agents that start at the origin heading +x, for times of one sign.

    Speed is ``clip(speed + accel * t, 0, inf)``, heading is ``yaw_rate * t``; positions are the
    midpoint-rule integral of the velocity on ``_SUBSTEPS`` substeps per 0.2 s.

    Args:
        speed_mps: (...,) initial speed.
        accel_mps2: (...,) tangential acceleration.
        yaw_rate_radps: (...,) yaw rate.
        times_s: (T,) increasing (or decreasing) times, all multiples of 0.2 s of one sign.

    Returns:
        (..., T, 2) positions in metres.
    """
    steps = int(round(np.abs(times_s).max() / STEP_S)) * _SUBSTEPS
    sign = 1.0 if times_s[-1] > 0 else -1.0
    dt = sign * STEP_S / _SUBSTEPS
    t_mid = (np.arange(steps) + 0.5) * dt  # (S,)
    speed = np.clip(speed_mps[..., None] + accel_mps2[..., None] * t_mid, 0.0, None)  # (..., S)
    heading = yaw_rate_radps[..., None] * t_mid
    step = np.stack([speed * np.cos(heading), speed * np.sin(heading)], axis=-1) * dt  # (..., S, 2)
    path = np.cumsum(step, axis=-2)
    index = np.round(np.abs(times_s) / STEP_S).astype(int) * _SUBSTEPS - 1
    return path[..., index, :]
