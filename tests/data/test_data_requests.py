import math

import numpy as np
import pytest

from benchmark.data import SceneError, extract_request, latest_state, scene_to_arrays
from benchmark.data.requests import valid_request_mask
from data_scenes import ORIGIN, blank_scene, moving_vehicle, put_vehicle


def _explicit_frame(x, y, px, py, heading):
    """x' = R(-heading) (x - p), one point at a time with explicit trigonometry."""
    dx, dy = x - px, y - py
    return dx * math.cos(heading) + dy * math.sin(heading), -dx * math.sin(heading) + dy * math.cos(heading)


def test_ground_truth_history_and_kinematics_in_the_agent_frame():
    scene = blank_scene()
    vx, vy = 3.0, 4.0  # heading atan2(4, 3), speed 5
    moving_vehicle(scene, 5, 30.0, -12.0, vx, vy, steps=[s for s in range(50) if s != 3], a=(0.6, 0.8))
    scene.prediction_requests.add(track_id=5, trajectory_tags=[2, 6])
    r = extract_request(scene_to_arrays(scene), 5, is_ood=True)

    heading = math.atan2(vy, vx)
    px, py = ORIGIN[0] + 30.0, ORIGIN[1] - 12.0
    for k in range(25):
        t = (k + 1) * 0.2
        expected = _explicit_frame(px + vx * t, py + vy * t, px, py, heading)
        assert r.ground_truth[k] == pytest.approx(expected, abs=1e-9)
        assert r.ground_truth[k] == pytest.approx((5.0 * t, 0.0), abs=1e-9)  # straight ahead at 5 m/s
    assert r.ground_truth.dtype == np.float64 and r.ground_truth.shape == (25, 2)
    assert r.history.shape == (25, 2) and r.history[-1] == pytest.approx((0.0, 0.0), abs=1e-9)
    assert r.history[0] == pytest.approx((-5.0 * 24 * 0.2, 0.0), abs=1e-9)  # oldest first
    assert r.history_mask.tolist() == [s != 3 for s in range(25)]
    assert r.history[3].tolist() == [0.0, 0.0]
    assert r.velocity == pytest.approx((5.0, 0.0)) and r.speed == pytest.approx(5.0)
    assert r.acceleration == pytest.approx((1.0, 0.0))
    assert r.trajectory_tags == ("kMoveForward", "kUniform")
    assert r.scene_tags["track"] == "Moscow" and r.is_ood is True
    assert r.state.offset == -1


def test_latest_state_interpolates_with_the_official_ratio():
    scene = blank_scene()
    # observed at past -2 (grid 23) and at future step 0 (grid 25), occluded at the prediction time
    put_vehicle(scene, 23, 9, 0.0, 0.0, yaw=-3.1, v=(2.0, 0.0), a=(0.3, 0.0))
    put_vehicle(scene, 25, 9, 6.0, 3.0, yaw=3.1, v=(5.0, 1.0), a=(0.9, 0.0))
    state = latest_state(scene_to_arrays(scene), 9)
    ratio = 2 / 3  # -offset / (1 - offset) for offset -2, not the 1/2 a linear time scale would give
    assert state.offset == -2
    assert state.position == pytest.approx((ORIGIN[0] + 6.0 * ratio, ORIGIN[1] + 3.0 * ratio))
    assert state.velocity == pytest.approx((2.0 + 3.0 * ratio, ratio))
    assert state.acceleration == pytest.approx((0.3 + 0.6 * ratio, 0.0))
    assert state.yaw == pytest.approx(-3.1 + 6.2 * ratio)  # no angle wrapping


def test_search_stops_at_minus_24():
    scene = blank_scene()
    put_vehicle(scene, 1, 4, 0.0, 0.0)  # past -24
    put_vehicle(scene, 25, 4, 10.0, 0.0)
    state = latest_state(scene_to_arrays(scene), 4)
    assert state.offset == -24
    assert state.position[0] == pytest.approx(ORIGIN[0] + 10.0 * 24 / 25)


def test_yaw_flip_for_a_reversing_vehicle():
    scene = blank_scene()
    moving_vehicle(scene, 3, 0.0, 0.0, -2.0, 0.0, yaw=0.0)  # nose to +x, moving to -x
    moving_vehicle(scene, 4, 0.0, 20.0, 0.0, 2.0, yaw=0.0)  # moving sideways: v . heading = 0, no flip
    scene.prediction_requests.add(track_id=3)
    arrays = scene_to_arrays(scene)
    r = extract_request(arrays, 3)
    assert r.state.heading == pytest.approx(math.pi)
    assert r.ground_truth[-1] == pytest.approx((10.0, 0.0), abs=1e-9)  # forward in the flipped frame
    assert r.velocity == pytest.approx((2.0, 0.0), abs=1e-12)
    assert latest_state(arrays, 4).heading == 0.0


@pytest.mark.parametrize(
    ("steps", "message"),
    [
        ([0] + list(range(25, 50)), "present only at past step -25"),
        (list(range(25, 50)), "not present in any past step"),
    ],
    ids=["only-at-minus-25", "absent"],
)
def test_missing_track_is_an_error_naming_scene_and_track(steps, message):
    scene = blank_scene("sc-1")
    for s in steps:
        put_vehicle(scene, s, 11, 0.0, 0.0)
    scene.prediction_requests.add(track_id=11)
    with pytest.raises(SceneError, match=rf"scene 'sc-1', track 11: vehicle track .*{message}"):
        extract_request(scene_to_arrays(scene), 11)


def test_incomplete_future_is_invalid_and_an_error_on_extraction():
    scene = blank_scene("sc-2")
    moving_vehicle(scene, 1, 0.0, 0.0, 1.0, 0.0, steps=range(45))
    moving_vehicle(scene, 2, 0.0, 9.0, 1.0, 0.0)
    scene.prediction_requests.add(track_id=1)
    scene.prediction_requests.add(track_id=2)
    arrays = scene_to_arrays(scene)
    assert valid_request_mask(arrays).tolist() == [False, True]
    with pytest.raises(SceneError, match=r"scene 'sc-2', track 1: .*present in 20 of the 25 future steps"):
        extract_request(arrays, 1)


def test_scene_without_future_gives_no_ground_truth_and_cannot_interpolate():
    scene = blank_scene("public", with_future=False)
    moving_vehicle(scene, 1, 0.0, 0.0, 1.0, 0.0, steps=range(25))
    moving_vehicle(scene, 2, 0.0, 9.0, 1.0, 0.0, steps=range(23))
    scene.prediction_requests.add(track_id=1)
    scene.prediction_requests.add(track_id=2)
    arrays = scene_to_arrays(scene)
    assert valid_request_mask(arrays).tolist() == [True, True]
    assert extract_request(arrays, 1).ground_truth is None
    with pytest.raises(SceneError, match=r"track 2: .*last seen at past step -3 .*future step 0, which is absent"):
        extract_request(arrays, 2)


def test_too_few_steps_is_an_error_naming_the_scene():
    scene = blank_scene("short")
    del scene.past_vehicle_tracks[-1]
    with pytest.raises(SceneError, match=r"scene 'short': past_vehicle_tracks has 24 steps; expected 25"):
        scene_to_arrays(scene)
    scene = blank_scene("short-future")
    del scene.future_vehicle_tracks[-5:]
    with pytest.raises(SceneError, match=r"future_vehicle_tracks has 20 steps; expected 25 \(or 0"):
        scene_to_arrays(scene)
