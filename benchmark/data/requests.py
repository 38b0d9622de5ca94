"""Prediction requests in the agent-centric frame (the official latest-state and frame rules).

The latest state of a track searches past steps -1, -2, ..., -24 (never -25); when the first hit is
at offset <= -2 every field is linearly interpolated towards the track's state at future step 0 with
ratio ``-offset / (1 - offset)`` (2/3 for offset -2, an official quirk kept as is), yaw without angle
wrapping. The frame heading is the yaw, plus pi when the velocity points backwards
(``v . (cos yaw, sin yaw) < 0``). A global point ``x`` maps to ``R(-heading) (x - p)``: the agent sits at
the origin heading +x, its left is +y. All of it in float64 (the official code uses float32).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from benchmark.data.arrays import FUTURE_STEPS, NOW, PAST_STEPS, TRAJECTORY_TAGS, SceneArrays
from benchmark.data.errors import SceneError

MAX_SEARCH = 24  # the latest-state search stops at past index -24; index -25 is never used


@dataclass(frozen=True, eq=False)
class AgentState:
    """A vehicle's state at the prediction time, global frame.

    Attributes:
        position: (2,) metres.
        velocity: (2,) m/s.
        acceleration: (2,) m/s^2.
        yaw: radians, as stored (or interpolated).
        heading: radians, ``yaw`` or ``yaw + pi`` when the vehicle moves backwards: the frame's +x.
        dimensions: (2,) (length, width) in metres, from the step the track was found at.
        offset: past index the state came from: -1 when present at the prediction time, -2..-24
            when interpolated towards future step 0.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: float
    heading: float
    dimensions: np.ndarray
    offset: int


@dataclass(frozen=True, eq=False)
class Request:
    """One prediction request, everything in the agent frame unless said otherwise.

    Attributes:
        scene_id: the scene.
        track_id: the vehicle to predict.
        state: the latest state in the global frame (defines the frame).
        ground_truth: (25, 2) float64 future positions in metres, or None when the scene has no future.
        history: (25, 2) float64 past positions, oldest first; row 24 is the prediction time (the
            origin when the track is observed then). Rows where ``history_mask`` is False are zeros.
        history_mask: (25,) bool, True where the track was observed.
        velocity: (2,) float64 m/s in the agent frame.
        acceleration: (2,) float64 m/s^2 in the agent frame.
        speed: |velocity| in m/s.
        trajectory_tags: names of the request's trajectory tags, in enum order.
        scene_tags: tag field name -> enum name.
        is_ood: True when the request belongs to a shifted split.
    """

    scene_id: str
    track_id: int
    state: AgentState
    ground_truth: np.ndarray | None
    history: np.ndarray
    history_mask: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    speed: float
    trajectory_tags: tuple[str, ...]
    scene_tags: Mapping[str, str]
    is_ood: bool

    def to_agent_frame(self, points: np.ndarray) -> np.ndarray:
        """Map global points (..., 2) to this request's agent frame (..., 2), metres."""
        return to_agent_frame(points, self.state.position, self.state.heading)


def to_agent_frame(points: np.ndarray, position: np.ndarray, heading: float) -> np.ndarray:
    """``R(-heading) (x - position)`` for global points (..., 2); returns (..., 2) float64."""
    c, s = np.cos(heading), np.sin(heading)
    return (np.asarray(points, dtype=np.float64) - position) @ np.array([[c, -s], [s, c]])


def rotate_to_agent(vectors: np.ndarray, heading: float) -> np.ndarray:
    """``R(-heading) v`` for global vectors (..., 2) (velocities, accelerations); (..., 2) float64."""
    return to_agent_frame(vectors, np.zeros(2), heading)


def frame_heading(yaw: float, velocity: np.ndarray) -> float:
    """The frame's heading: ``yaw + pi`` when ``velocity . (cos yaw, sin yaw) < 0`` (strictly), else ``yaw``."""
    forward = float(velocity[0]) * np.cos(yaw) + float(velocity[1]) * np.sin(yaw)
    return float(yaw + np.pi) if forward < 0 else float(yaw)


FOUND, ONLY_AT_FIRST_STEP, ABSENT, NO_FUTURE_STATE = 0, 1, 2, 3  # outcomes of latest_steps


def latest_steps(valid: np.ndarray, has_future: bool) -> tuple[np.ndarray, np.ndarray]:
    """The latest-state search for k tracks at once.

    Args:
        valid: (k, 50) bool presence of each track on the step grid.
        has_future: whether the scene has its future steps.

    Returns:
        step: (k,) int64 grid step (0..24) of the last presence in past steps -1..-24 (``step - 25`` is
            the official offset), meaningful where ``outcome`` is ``FOUND``.
        outcome: (k,) int64 ``FOUND``; ``ONLY_AT_FIRST_STEP`` (present only at -25, which the search
            never reaches); ``ABSENT``; ``NO_FUTURE_STATE`` (found before -1, and the interpolation needs
            the state at future step 0, which is absent).
    """
    seen = valid[:, NOW - MAX_SEARCH + 1 : NOW + 1]
    any_seen = seen.any(axis=1)
    step = NOW - np.argmax(seen[:, ::-1], axis=1)
    next_known = has_future & valid[:, PAST_STEPS]
    outcome = np.where(~any_seen, np.where(valid[:, 0], ONLY_AT_FIRST_STEP, ABSENT),
                       np.where((step < NOW) & ~next_known, NO_FUTURE_STATE, FOUND))
    return step.astype(np.int64), outcome.astype(np.int64)


def latest_step(valid: np.ndarray, has_future: bool, scene_id: str, track_id: int) -> int:
    """:func:`latest_steps` for one track (``valid`` (50,)), raising for the outcomes other than ``FOUND``.

    Raises:
        SceneError: kind ``"track_missing"`` when the track is not in past steps -1..-24 (naming
            whether it appears only at -25), ``"no_future_state"`` when interpolation needs future
            step 0 and the track (or the whole future) is absent there.
    """
    steps, outcomes = latest_steps(valid[None], has_future)
    step, outcome = int(steps[0]), int(outcomes[0])
    if outcome in (ONLY_AT_FIRST_STEP, ABSENT):
        why = ("is present only at past step -25; the latest state searches -1..-24" if outcome == ONLY_AT_FIRST_STEP
               else "is not present in any past step")
        raise SceneError("track_missing", f"vehicle track {why}", scene_id=scene_id, track_id=track_id)
    if outcome == NO_FUTURE_STATE:
        raise SceneError(
            "no_future_state",
            f"vehicle track is last seen at past step {step - PAST_STEPS} and interpolating to the prediction "
            "time needs its state at future step 0, which is absent",
            scene_id=scene_id, track_id=track_id,
        )
    return step


def latest_state(arrays: SceneArrays, track_id: int) -> AgentState:
    """The latest state of vehicle ``track_id`` (search -1..-24, interpolation, yaw flip).

    Raises:
        SceneError: as :func:`latest_step`.
    """
    v = arrays.vehicles
    row = v.row(track_id)
    valid = v.valid[row] if row is not None else np.zeros(v.valid.shape[1], dtype=bool)
    step = latest_step(valid, arrays.has_future, arrays.scene_id, track_id)
    offset = step - PAST_STEPS
    position, velocity = v.position[row, step], v.velocity[row, step]
    acceleration, yaw = v.acceleration[row, step], float(v.yaw[row, step])
    if offset <= -2:
        ratio = -offset / (1.0 - offset)
        nxt = PAST_STEPS
        position = position + (v.position[row, nxt] - position) * ratio
        velocity = velocity + (v.velocity[row, nxt] - velocity) * ratio
        acceleration = acceleration + (v.acceleration[row, nxt] - acceleration) * ratio
        yaw = yaw + (float(v.yaw[row, nxt]) - yaw) * ratio
    return AgentState(
        position=np.array(position), velocity=np.array(velocity), acceleration=np.array(acceleration),
        yaw=yaw, heading=frame_heading(yaw, velocity), dimensions=np.array(v.dimensions[row, step]),
        offset=offset,
    )


def future_complete(track_ids: np.ndarray, valid: np.ndarray, request_ids: np.ndarray, has_future: bool) -> np.ndarray:
    """(Q,) bool: requests whose vehicle is present in all 25 future steps.

    Args:
        track_ids: (V,) sorted vehicle ids of the grid.
        valid: (V, 50) presence grid.
        request_ids: (Q,) requested track ids.
        has_future: False for a scene whose futures were held back: it cannot be checked, and all of
            its requests count as valid, as in the official dataset code.
    """
    if not has_future:
        return np.ones(request_ids.shape[0], dtype=bool)
    rows = np.searchsorted(track_ids, request_ids)
    known = rows < track_ids.shape[0]
    known[known] = track_ids[rows[known]] == request_ids[known]
    out = np.zeros(request_ids.shape[0], dtype=bool)
    out[known] = valid[rows[known], PAST_STEPS:].all(axis=1)
    return out


def valid_request_mask(arrays: SceneArrays) -> np.ndarray:
    """(Q,) bool: the scene's valid requests (:func:`future_complete`)."""
    v = arrays.vehicles
    return future_complete(v.ids, v.valid, arrays.request_track_ids, arrays.has_future)


def extract_request(arrays: SceneArrays, track_id: int, *, is_ood: bool = False) -> Request:
    """The request for vehicle ``track_id`` of the scene, in its agent frame.

    Args:
        arrays: the scene.
        track_id: a track id of ``prediction_requests``.
        is_ood: whether the request belongs to a shifted split (the split knows, the scene does not).

    Raises:
        SceneError: ``"not_requested"`` if the scene has no request for the track, the errors of
            :func:`latest_state`, or ``"future_missing"`` if the scene has futures but the track is not
            present in all 25 of them.
    """
    matches = np.flatnonzero(arrays.request_track_ids == track_id)
    if matches.size == 0:
        raise SceneError("not_requested", "the scene has no prediction request for this track",
                         scene_id=arrays.scene_id, track_id=track_id)
    state = latest_state(arrays, track_id)
    v = arrays.vehicles
    row = v.row(track_id)
    ground_truth = None
    if arrays.has_future:
        present = v.valid[row, PAST_STEPS:]
        if not present.all():
            raise SceneError("future_missing", f"vehicle track is present in {int(present.sum())} of the "
                             f"{FUTURE_STEPS} future steps; a valid request needs all",
                             scene_id=arrays.scene_id, track_id=track_id)
        ground_truth = to_agent_frame(v.position[row, PAST_STEPS:], state.position, state.heading)
    history_mask = v.valid[row, :PAST_STEPS].copy()
    history = to_agent_frame(v.position[row, :PAST_STEPS], state.position, state.heading)
    history[~history_mask] = 0.0
    velocity = rotate_to_agent(state.velocity, state.heading)
    tags = arrays.request_tags[matches[0]]
    return Request(
        scene_id=arrays.scene_id,
        track_id=int(track_id),
        state=state,
        ground_truth=ground_truth,
        history=history,
        history_mask=history_mask,
        velocity=velocity,
        acceleration=rotate_to_agent(state.acceleration, state.heading),
        speed=float(np.hypot(*state.velocity)),
        trajectory_tags=tuple(name for name, on in zip(TRAJECTORY_TAGS, tags) if on),
        scene_tags=arrays.scene_tags,
        is_ood=bool(is_ood),
    )
