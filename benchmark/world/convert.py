"""SUMO conventions to Shifts conventions, and the sensing noise of recorded tracks.

SUMO reports a vehicle's angle in degrees clockwise from north and its position at the middle of the
front bumper; Shifts wants the yaw in radians counter-clockwise from +x and the box centre.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi


def sumo_angle_to_yaw(angle_deg: np.ndarray | float) -> np.ndarray:
    """Yaw in radians (counter-clockwise from +x) of a SUMO angle (degrees clockwise from north).

    North (0 deg) is +y, i.e. yaw pi/2; east (90 deg) is yaw 0.
    """
    return wrap_angle(np.radians(90.0 - np.asarray(angle_deg, dtype=np.float64)))


def front_to_centre(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, length_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Box centre of vehicles whose front-bumper middle is at (x, y), heading ``yaw``, of ``length_m``.

    centre = front - (length / 2) (cos yaw, sin yaw).
    """
    half = 0.5 * np.asarray(length_m, dtype=np.float64)
    return x - half * np.cos(yaw), y - half * np.sin(yaw)


def heading_vectors(magnitude: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Global-frame (x, y) components of a speed or acceleration along the heading ``yaw``."""
    return magnitude * np.cos(yaw), magnitude * np.sin(yaw)


def to_agent_frame(points: np.ndarray, origin: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Map global (N, T, 2) points into each agent's frame: x' = R(-yaw) (x - origin).

    Args:
        points: (N, T, 2) global positions.
        origin: (N, 2) agent positions at the prediction time.
        yaw: (N,) agent yaws at the prediction time.
    """
    d = points - origin[:, None, :]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)
