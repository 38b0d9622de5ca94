import math

import pytest
import torch

from baselines.rip import EnsembleConfig, aggregate, rip_combine
from benchmark.errors import BenchmarkError


def _members():
    """Two members, one request, two modes each, the modes 100 m apart so that scores = log weights."""
    far = torch.zeros(2, 1, 2, 25, 2)
    far[:, :, 1] = 100.0  # mode 1 of both members at (100, 100)
    far[1, :, 0] = 1000.0  # member 1's mode 0 far from everything
    log_w = torch.log(torch.tensor([[[0.8, 0.2]], [[0.4, 0.6]]]))
    u = torch.tensor([[1.0], [3.0]])
    return far, log_w, u


def test_one_member_is_returned_unchanged():
    traj, log_w, u = _members()
    out = rip_combine(traj[:1], log_w[:1], u[:1], EnsembleConfig())
    torch.testing.assert_close(out[0], traj[0])
    torch.testing.assert_close(out[1], log_w[0].softmax(-1))
    torch.testing.assert_close(out[2], u[0])


def test_plans_are_scored_by_every_member_and_aggregated():
    traj, log_w, u = _members()
    # plan (0,0) of member 0: log 0.8 under member 0, ~ -inf under member 1 (1000 m from its nearest mode)
    # plan (100,100) of either member: log 0.2 under member 0, log 0.6 under member 1
    # plan (1000,1000) of member 1: ~ -inf under member 0, log 0.4 under member 1
    plans, weights, _ = rip_combine(traj, log_w, u, EnsembleConfig(size=2, plan_aggregation="max"), num_modes=2)
    assert plans.shape == (1, 2, 25, 2)
    assert [plans[0, j, 0, 0].item() for j in range(2)] == [0.0, 100.0]  # best-case: log 0.8, log 0.6
    assert weights[0].tolist() == pytest.approx([0.8 / 1.4, 0.6 / 1.4], rel=1e-5)
    plans, weights, _ = rip_combine(traj, log_w, u, EnsembleConfig(size=2, plan_aggregation="min"), num_modes=1)
    assert plans[0, 0, 0, 0].item() == 100.0  # worst-case: the only plan no member rules out
    assert weights[0].tolist() == [1.0]


def test_weights_sum_to_one_and_modes_keep_their_count():
    torch.manual_seed(0)
    traj = torch.randn(3, 4, 5, 25, 2).cumsum(dim=3)
    log_w = torch.randn(3, 4, 5).log_softmax(-1)
    plans, weights, u = rip_combine(traj, log_w, torch.randn(3, 4), EnsembleConfig(size=3))
    assert plans.shape == (4, 5, 25, 2) and weights.shape == (4, 5) and u.shape == (4,)
    torch.testing.assert_close(weights.sum(-1), torch.ones(4))


@pytest.mark.parametrize(
    ("rule", "expected"),
    [("mean", 2.0), ("min", 1.0), ("max", 3.0), ("mean_plus_std", 3.0), ("mean_minus_std", 1.0)],
)
def test_uncertainty_aggregations(rule, expected):
    traj, log_w, u = _members()
    _, _, out = rip_combine(traj, log_w, u, EnsembleConfig(size=2, uncertainty_aggregation=rule))
    assert out.item() == pytest.approx(expected)


def test_std_is_the_population_std():
    assert aggregate(torch.tensor([[0.0], [2.0], [4.0]]), "mean_plus_std").item() == pytest.approx(2 + math.sqrt(8 / 3))


def test_unknown_aggregation_is_rejected():
    with pytest.raises(BenchmarkError, match="plan_aggregation must be one of mean, min, max"):
        EnsembleConfig(size=2, plan_aggregation="wcm")
