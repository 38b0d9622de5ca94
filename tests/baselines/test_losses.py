import numpy as np
import pytest
import torch
from scipy.special import logsumexp

from baselines.losses import mixture_nll, motion_loss
from benchmark.metrics import per_request_metrics


def reference_cnll(trajectories, weights, ground_truth):
    """cNLL of docs/metrics.md written from the definition: a loop over requests and modes, scipy's logsumexp."""
    out = []
    for p, w, g in zip(trajectories, weights, ground_truth):
        terms = []
        for k in range(len(w)):
            squared = sum(float(np.sum((p[k, t] - g[t]) ** 2)) for t in range(len(g)))
            terms.append(-0.5 * squared)
        out.append(-logsumexp(terms, b=w))
    return np.array(out)


def _random(seed, n=7, k=5, spread=3.0):
    rng = np.random.default_rng(seed)
    gt = np.cumsum(rng.normal(1.0, 0.5, (n, 25, 2)), axis=1)
    traj = gt[:, None] + rng.normal(0.0, spread, (n, k, 25, 2))
    weights = rng.dirichlet(np.ones(k), n)
    return traj, weights, gt


def _nll(traj, weights, gt):
    with np.errstate(divide="ignore"):
        log_w = torch.from_numpy(np.log(weights))
    return mixture_nll(torch.from_numpy(traj), log_w, torch.from_numpy(gt)).numpy()


@pytest.mark.parametrize("seed", range(4))
def test_mixture_nll_matches_the_definition(seed):
    traj, weights, gt = _random(seed)
    np.testing.assert_allclose(_nll(traj, weights, gt), reference_cnll(traj, weights, gt), rtol=1e-10)


def test_mixture_nll_stays_finite_for_far_modes():
    # every mode ~ 100 m off: exp(-1/2 * sum) underflows to 0 in a naive implementation
    traj, weights, gt = _random(0, spread=100.0)
    nll = _nll(traj, weights, gt)
    assert np.isfinite(nll).all() and (nll > 1e4).all()
    np.testing.assert_allclose(nll, reference_cnll(traj, weights, gt), rtol=1e-10)


def test_zero_weight_modes_do_not_count():
    traj, weights, gt = _random(1)
    weights[:, 0] = 0.0
    weights /= weights.sum(axis=1, keepdims=True)
    far = traj.copy()
    far[:, 0] += 1e3  # moving a zero-weight mode changes nothing
    np.testing.assert_allclose(_nll(traj, weights, gt), _nll(far, weights, gt), rtol=1e-12)


@pytest.mark.parametrize(
    ("offset", "expected"),
    [pytest.param(0.0, 0.0, id="exact-mode-of-weight-1-gives-0"),
     pytest.param(1.0, 25.0, id="offset-(1,1)-gives-1/2*25*2")],
)
def test_hand_computed_cases(offset, expected):
    gt = np.zeros((1, 25, 2))
    traj = np.full((1, 1, 25, 2), offset)
    assert _nll(traj, np.ones((1, 1)), gt)[0] == pytest.approx(expected)


def test_two_equal_modes_of_half_weight_equal_one_mode():
    gt = np.zeros((1, 25, 2))
    traj = np.full((1, 2, 25, 2), 0.5)
    assert _nll(traj, np.full((1, 2), 0.5), gt)[0] == pytest.approx(0.5 * 25 * 2 * 0.25)


@pytest.mark.parametrize("spread", [0.5, 3.0, 100.0])
def test_mixture_nll_equals_the_scorer_cnll_on_the_same_tensors(spread):
    traj, weights, gt = _random(5, n=50, spread=spread)
    traj, weights = traj.astype(np.float32), weights.astype(np.float32)
    scorer = per_request_metrics(traj, weights, gt)["cnll"]
    ours = mixture_nll(torch.from_numpy(traj).double(), torch.from_numpy(weights).double().log(), torch.from_numpy(gt))
    np.testing.assert_allclose(ours.numpy(), scorer, rtol=1e-12)


def test_motion_loss_is_nll_plus_rmse_with_the_plain_rmse_gradient():
    traj, weights, gt = (torch.from_numpy(a).float() for a in _random(2))
    logits = torch.log(weights).requires_grad_(True)
    u = torch.randn(7, requires_grad=True)
    loss = motion_loss(traj, logits, u, gt, torch.ones(7, dtype=torch.bool), uncertainty_weight=0.5)
    nll = mixture_nll(traj, torch.log_softmax(logits, -1), gt)
    rmse = (u - nll.detach()).square().mean().sqrt()
    assert loss.nll.item() == pytest.approx(nll.mean().item(), rel=1e-6)
    assert loss.uncertainty_rmse.item() == pytest.approx(rmse.item(), rel=1e-6)
    assert loss.total.item() == pytest.approx((nll.mean() + 0.5 * rmse).item(), rel=1e-6)
    (grad_u,) = torch.autograd.grad(loss.total, u)
    (grad_ref,) = torch.autograd.grad(0.5 * rmse, u)
    torch.testing.assert_close(grad_u, grad_ref)


def test_motion_loss_leaves_out_requests_without_ground_truth():
    traj, weights, gt = (torch.from_numpy(a).float() for a in _random(3))
    mask = torch.tensor([True, False, True, True, False, True, True])
    spoiled = gt.clone()
    spoiled[~mask] = 1e4
    u = torch.zeros(7)
    a = motion_loss(traj, weights.log(), u, gt, mask)
    b = motion_loss(traj, weights.log(), u, spoiled, mask)
    assert a.total.item() == b.total.item()
    assert a.nll.item() == pytest.approx(mixture_nll(traj[mask], weights[mask].log(), gt[mask]).mean().item())
