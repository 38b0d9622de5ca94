import numpy as np
import pytest
import torch

from baselines.constant_velocity import ConstantVelocity, ConstantVelocityConfig
from benchmark.errors import BenchmarkError

T = np.arange(1, 26) * 0.2


def _batch(velocity, acceleration=None, torch_tensors=False):
    v = np.asarray(velocity, dtype=np.float32)
    a = np.zeros_like(v) if acceleration is None else np.asarray(acceleration, dtype=np.float32)
    if torch_tensors:
        v, a = torch.from_numpy(v), torch.from_numpy(a)
    return {"velocity": v, "acceleration": a}


def test_straight_mode_moves_at_constant_speed_along_the_velocity():
    p = ConstantVelocity(ConstantVelocityConfig()).predict(_batch([[10.0, 0.0], [0.0, 5.0]]))
    np.testing.assert_allclose(p.trajectories[0, 0], np.stack([10 * T, 0 * T], 1), atol=1e-4)
    np.testing.assert_allclose(p.trajectories[1, 0], np.stack([0 * T, 5 * T], 1), atol=1e-4)


def test_braking_mode_stops_and_never_reverses():
    config = ConstantVelocityConfig(accelerations_mps2=(-2.0,), yaw_rates_radps=(0.0,), prior_weights=(1.0,))
    p = ConstantVelocity(config).predict(_batch([[2.0, 0.0]]))
    x = p.trajectories[0, 0, :, 0]
    assert x[-1] == pytest.approx(2.0**2 / (2 * 2.0), abs=0.01)  # v^2 / (2 a) = 1 m
    assert (np.diff(x) >= -1e-6).all()


def test_turning_modes_are_mirror_images():
    p = ConstantVelocity(ConstantVelocityConfig()).predict(_batch([[8.0, 0.0]]))
    left, right = p.trajectories[0, 3], p.trajectories[0, 4]
    assert left[-1, 1] > 1.0
    np.testing.assert_allclose(left[:, 0], right[:, 0], atol=1e-5)
    np.testing.assert_allclose(left[:, 1], -right[:, 1], atol=1e-5)


def test_weights_are_the_normalised_prior():
    config = ConstantVelocityConfig((0.0, 1.0), (0.0, 0.0), (3.0, 1.0))
    p = ConstantVelocity(config).predict(_batch([[1.0, 0.0], [2.0, 0.0]]))
    np.testing.assert_allclose(p.weights, [[0.75, 0.25], [0.75, 0.25]])


def test_uncertainty_formula():
    # U = 0.1 * |v| * 5 + 1/2 * |a| * 25
    p = ConstantVelocity(ConstantVelocityConfig()).predict(_batch([[3.0, 4.0], [0.0, 0.0]], [[0.0, 0.0], [0.6, 0.8]]))
    np.testing.assert_allclose(p.uncertainty, [0.1 * 5 * 5, 0.5 * 1.0 * 25], rtol=1e-6)


def test_numpy_and_torch_batches_give_the_same_prediction():
    v, a = [[7.0, 1.0], [3.0, -2.0]], [[0.5, 0.1], [-1.0, 0.3]]
    cv = ConstantVelocity(ConstantVelocityConfig())
    x, y = cv.predict(_batch(v, a)), cv.predict(_batch(v, a, torch_tensors=True))
    np.testing.assert_array_equal(x.trajectories, y.trajectories)
    np.testing.assert_array_equal(x.uncertainty, y.uncertainty)


def test_config_with_mismatched_lists_is_rejected():
    with pytest.raises(BenchmarkError, match="got 2 accelerations, 1 yaw rates, 2 weights"):
        ConstantVelocityConfig((0.0, 1.0), (0.0,), (0.5, 0.5))


def test_config_with_negative_weight_is_rejected():
    with pytest.raises(BenchmarkError, match="prior weights must be >= 0"):
        ConstantVelocityConfig((0.0, 1.0), (0.0, 0.0), (1.5, -0.5))
