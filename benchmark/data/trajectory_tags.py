"""Trajectory tags of prediction requests, computed from their motion in the agent frame.

Definitions (Shifts, ``TrajectoryTag``), for a request whose agent sits at the origin heading +x at
the prediction time, with T future positions at 0.2 s steps:

- moved: the largest distance from the origin reached in the future (robust to jitter and U-turns).
- kStationary: moved < 0.5 m. No direction tag then.
- direction, from the final heading (the direction of travel over the last metre of the future):
  kMoveLeft / kMoveRight when moved >= 2 m and it turned by pi/12 .. 3pi/4 to the left (+) / right (-);
  kMoveBack when it turned by more than 3pi/4; kMoveForward otherwise (below pi/12, or a turn
  shorter than 2 m).
- kAcceleration / kDeceleration: some 2-second stretch of the trajectory (including the origin) whose
  least-squares kinematic fit ``p(t) = p0 + v t + a t^2 / 2`` has an along-track acceleration above
  +0.3 / below -0.3 m/s^2; kUniform when no stretch exceeds 0.3 m/s^2 either way.
- kStopping: moved > 0.5 m and final speed < 0.25 m/s (the speed over the last 0.4 s).
- kStarting: initial speed < 0.25 m/s (over the last 0.4 s of the past, or the first 0.4 s of the
  future when no past is given) and moved > 0.5 m.
"""

from __future__ import annotations

import numpy as np

from benchmark.errors import BenchmarkError
from benchmark.formats import shifts_pb2 as pb

STEP_S = 0.2
TAG_NAMES: tuple[str, ...] = tuple(pb.TrajectoryTag.Name(i) for i in range(len(pb.TrajectoryTag.keys())))
NUM_TAGS = len(TAG_NAMES)

STATIONARY_M = 0.5
TURN_MIN_MOVE_M = 2.0
FORWARD_MAX_RAD = np.pi / 12
TURN_MAX_RAD = 3 * np.pi / 4
ACCEL_THRESHOLD_MS2 = 0.3
FIT_WINDOW_S = 2.0
STOP_SPEED_MS = 0.25
HEADING_BASE_M = 1.0  # final heading is measured over the last metre travelled


def _final_heading(points: np.ndarray) -> np.ndarray:
    """(N,) heading of travel at the end: from the last point at least 1 m before the final one."""
    end = points[:, -1:, :]
    dist = np.linalg.norm(points - end, axis=2)  # (N, T+1)
    far = dist >= HEADING_BASE_M
    has = far.any(axis=1)
    # index of the last point that is at least HEADING_BASE_M away from the end
    last = points.shape[1] - 1 - np.argmax(far[:, ::-1], axis=1)
    start = points[np.arange(len(points)), last]
    d = end[:, 0, :] - start
    heading = np.arctan2(d[:, 1], d[:, 0])
    return np.where(has, heading, 0.0)


def _fit_matrix(n: int, step_s: float) -> np.ndarray:
    """(3, n) least-squares pseudo-inverse for p(t) = c0 + c1 t + c2 t^2 / 2 over n samples."""
    t = np.arange(n) * step_s
    design = np.stack([np.ones(n), t, 0.5 * t**2], axis=1)
    return np.linalg.pinv(design)


def _along_track_accel(points: np.ndarray, step_s: float) -> np.ndarray:
    """(N, W) along-track accelerations of every 2-second sliding window over ``points`` (N, M, 2)."""
    n = int(round(FIT_WINDOW_S / step_s)) + 1
    m = points.shape[1]
    if m < n:
        return np.zeros((points.shape[0], 0))
    windows = np.stack([points[:, i : i + n] for i in range(m - n + 1)], axis=1)  # (N, W, n, 2)
    coef = np.einsum("kn,bwnd->bwkd", _fit_matrix(n, step_s), windows)  # (N, W, 3, 2)
    t_mid = 0.5 * (n - 1) * step_s
    vel = coef[:, :, 1] + coef[:, :, 2] * t_mid  # (N, W, 2) velocity at the window centre
    acc = coef[:, :, 2]
    speed = np.linalg.norm(vel, axis=2)
    disp = windows[:, :, -1] - windows[:, :, 0]
    # a vehicle at rest has no heading: fall back to the window's net displacement direction
    direction = np.where(speed[..., None] > 0.1, vel, disp)
    norm = np.linalg.norm(direction, axis=2)
    along = np.einsum("bwd,bwd->bw", acc, direction) / np.maximum(norm, 1e-9)
    return np.where(norm > 1e-6, along, 0.0)


def trajectory_tags(future: np.ndarray, past: np.ndarray | None = None, step_s: float = STEP_S) -> np.ndarray:
    """Trajectory tags of N requests.

    Args:
        future: (N, T, 2) future positions in the agent frame, metres (the agent at the origin heading
            +x at the prediction time).
        past: optional (N, P, 2) past positions in the same frame, the last one at the prediction
            time; only its last 0.4 s are used (initial speed). NaN rows fall back to the future.
        step_s: time between positions.

    Returns:
        (N, 10) bool array; column k is ``TrajectoryTag`` value k (kMoveLeft = 0, ..., kStationary = 9).

    Raises:
        BenchmarkError: on inputs of the wrong shape or with non-finite future positions.
    """
    future = np.asarray(future, dtype=np.float64)
    if future.ndim != 3 or future.shape[2] != 2 or future.shape[1] < 3:
        raise BenchmarkError(f"future must have shape (N, T>=3, 2); got {future.shape}")
    if not np.isfinite(future).all():
        raise BenchmarkError("future positions must be finite")
    n = future.shape[0]
    origin = np.zeros((n, 1, 2))
    points = np.concatenate([origin, future], axis=1)  # (N, T+1, 2)
    moved = np.linalg.norm(future, axis=2).max(axis=1)
    stationary = moved < STATIONARY_M
    turn = (_final_heading(points) + np.pi) % (2 * np.pi) - np.pi
    long_enough = moved >= TURN_MIN_MOVE_M
    in_turn = (np.abs(turn) >= FORWARD_MAX_RAD) & (np.abs(turn) <= TURN_MAX_RAD) & long_enough
    back = (np.abs(turn) > TURN_MAX_RAD) & long_enough
    left = in_turn & (turn > 0)
    right = in_turn & (turn < 0)
    forward = ~stationary & ~left & ~right & ~back

    acc = _along_track_accel(points, step_s)
    accelerating = (acc > ACCEL_THRESHOLD_MS2).any(axis=1)
    decelerating = (acc < -ACCEL_THRESHOLD_MS2).any(axis=1)
    uniform = ~accelerating & ~decelerating

    final_speed = np.linalg.norm(points[:, -1] - points[:, -3], axis=1) / (2 * step_s)
    initial_speed = np.linalg.norm(points[:, 2] - points[:, 0], axis=1) / (2 * step_s)
    if past is not None:
        past = np.asarray(past, dtype=np.float64)
        if past.ndim != 3 or past.shape[0] != n or past.shape[2] != 2 or past.shape[1] < 3:
            raise BenchmarkError(f"past must have shape ({n}, P>=3, 2); got {past.shape}")
        from_past = np.linalg.norm(past[:, -1] - past[:, -3], axis=1) / (2 * step_s)
        initial_speed = np.where(np.isfinite(from_past), from_past, initial_speed)
    stopping = (moved > STATIONARY_M) & (final_speed < STOP_SPEED_MS)
    starting = (moved > STATIONARY_M) & (initial_speed < STOP_SPEED_MS)

    out = np.zeros((n, NUM_TAGS), dtype=bool)
    for value, column in (
        (pb.kMoveLeft, left), (pb.kMoveRight, right), (pb.kMoveForward, forward), (pb.kMoveBack, back),
        (pb.kAcceleration, accelerating), (pb.kDeceleration, decelerating), (pb.kUniform, uniform),
        (pb.kStopping, stopping), (pb.kStarting, starting), (pb.kStationary, stationary),
    ):
        out[:, value] = column
    return out


def tag_lists(tags: np.ndarray) -> list[list[int]]:
    """Per request the list of ``TrajectoryTag`` values set in a (N, 10) bool array, ascending."""
    return [np.nonzero(row)[0].tolist() for row in np.asarray(tags, dtype=bool)]
