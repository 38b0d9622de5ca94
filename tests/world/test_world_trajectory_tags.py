import numpy as np
import pytest

from benchmark.data.trajectory_tags import TAG_NAMES, tag_lists, trajectory_tags
from benchmark.errors import BenchmarkError

T = np.arange(1, 26) * 0.2  # future times, s


def _tags(future, past=None):
    row = trajectory_tags(np.asarray(future)[None], None if past is None else np.asarray(past)[None])[0]
    return {TAG_NAMES[i] for i in np.nonzero(row)[0]}


def _arc(radius, speed, sign):
    """Quarter-turn-ish arc at constant speed starting at the origin heading +x; sign +1 left."""
    phi = speed * T / radius
    return np.stack([radius * np.sin(phi), sign * radius * (1 - np.cos(phi))], axis=1)


def test_straight_constant_speed_is_forward_uniform():
    assert _tags(np.stack([10 * T, 0 * T], 1)) == {"kMoveForward", "kUniform"}


def test_left_and_right_turns():
    # 10 m/s on a 40 m radius: 50 m travelled, 1.25 rad turned (between pi/12 and 3pi/4)
    assert _tags(_arc(40.0, 10.0, +1)) == {"kMoveLeft", "kUniform"}
    assert _tags(_arc(40.0, 10.0, -1)) == {"kMoveRight", "kUniform"}


def test_u_turn_is_back():
    # a 5 m radius at 3 m/s turns 3 rad > 3pi/4
    assert "kMoveBack" in _tags(_arc(5.0, 3.0, +1))


def test_small_turn_below_two_metres_is_forward():
    # turning a right angle while moving only 1.5 m: too short to be a turn
    fut = _arc(1.0, 0.3, +1)
    assert np.linalg.norm(fut, axis=1).max() < 2.0
    assert "kMoveLeft" not in _tags(fut) and "kMoveForward" in _tags(fut)


def test_stationary():
    fut = np.full((25, 2), 0.0) + np.array([0.1, -0.05])
    assert _tags(fut) == {"kStationary", "kUniform"}


def test_stopping_and_deceleration():
    # from 8 m/s braking at 2 m/s^2: stops after 4 s and stays
    t = np.minimum(T, 4.0)
    fut = np.stack([8 * t - t**2, 0 * t], 1)
    assert _tags(fut) == {"kMoveForward", "kDeceleration", "kStopping"}


def test_starting_and_acceleration():
    fut = np.stack([0.75 * T**2, 0 * T], 1)  # 1.5 m/s^2 from rest
    past = np.zeros((25, 2))
    assert _tags(fut, past) == {"kMoveForward", "kAcceleration", "kStarting"}
    # a past that was moving at 5 m/s is not a start
    moving_past = np.stack([5 * (np.arange(-24, 1) * 0.2), np.zeros(25)], 1)
    assert "kStarting" not in _tags(fut, moving_past)


def test_gentle_acceleration_below_threshold_is_uniform():
    fut = np.stack([10 * T + 0.1 * T**2, 0 * T], 1)  # 0.2 m/s^2
    assert _tags(fut) == {"kMoveForward", "kUniform"}


def test_vectorised_rows_match_single_rows():
    futures = np.stack([np.stack([10 * T, 0 * T], 1), _arc(40.0, 10.0, +1), np.zeros((25, 2))])
    whole = trajectory_tags(futures)
    for i in range(3):
        np.testing.assert_array_equal(whole[i], trajectory_tags(futures[i : i + 1])[0])
    assert tag_lists(whole)[2] == [6, 9]  # kUniform, kStationary


def test_bad_shape_is_rejected():
    with pytest.raises(BenchmarkError, match=r"future must have shape \(N, T>=3, 2\); got \(25, 2\)"):
        trajectory_tags(np.zeros((25, 2)))
