import numpy as np
import pytest

from benchmark.world.convert import front_to_centre, sumo_angle_to_yaw, to_agent_frame, wrap_angle


@pytest.mark.parametrize(
    "angle_deg, yaw",
    [(0.0, np.pi / 2), (90.0, 0.0), (180.0, -np.pi / 2), (270.0, -np.pi), (45.0, np.pi / 4), (135.0, -np.pi / 4)],
    ids=["north", "east", "south", "west", "north-east", "south-east"],
)
def test_sumo_angle_to_yaw(angle_deg, yaw):
    assert sumo_angle_to_yaw(angle_deg) == pytest.approx(yaw)


def test_yaw_is_wrapped():
    yaw = sumo_angle_to_yaw(np.array([-90.0, 450.0, 360.0]))
    assert np.all(yaw >= -np.pi) and np.all(yaw < np.pi)
    np.testing.assert_allclose(yaw, [-np.pi, 0.0, np.pi / 2], atol=1e-12)


def test_front_bumper_to_centre_by_hand():
    # a 4 m car heading north-east with its front at (10, 10): centre 2 m back along the heading
    x, y = front_to_centre(np.array([10.0]), np.array([10.0]), np.array([np.pi / 4]), np.array([4.0]))
    assert x[0] == pytest.approx(10 - np.sqrt(2)) and y[0] == pytest.approx(10 - np.sqrt(2))
    # heading west (SUMO 270 deg): the centre is east of the front bumper
    yaw = sumo_angle_to_yaw(270.0)
    x, y = front_to_centre(np.array([0.0]), np.array([5.0]), np.array([yaw]), np.array([12.0]))
    assert x[0] == pytest.approx(6.0) and y[0] == pytest.approx(5.0)


def test_agent_frame_puts_agent_at_origin_heading_x():
    pts = np.array([[[1.0, 2.0], [1.0, 5.0], [0.0, 2.0]]])  # the agent heads +y from (1, 2)
    out = to_agent_frame(pts, np.array([[1.0, 2.0]]), np.array([np.pi / 2]))
    np.testing.assert_allclose(out[0], [[0, 0], [3, 0], [0, 1]], atol=1e-12)  # ahead is +x, its left +y


def test_wrap_angle():
    np.testing.assert_allclose(wrap_angle(np.array([3 * np.pi, -3 * np.pi / 2])), [-np.pi, np.pi / 2])
