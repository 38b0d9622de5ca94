"""Calibration of the mode weights (ECE, Brier), Spearman of U, the energy score and OOD PR-AUC: hand cases,
sampling checks and slow references written from docs/metrics.md."""

import math

import numpy as np
import pytest
from _metrics_reference import reference_energy_score
from scipy.stats import spearmanr

from benchmark.metrics import (
    ECE_BINS,
    mode_spread,
    ood_pr_auc,
    per_request_metrics,
    rank_modes,
    reliability,
    score_requests,
    spearman,
)

T = 25


def calibrated_requests(rng, n, k, sharpen=1.0):
    """Requests whose hit (the mode nearest the truth) is drawn with probability equal to its weight.

    ``sharpen`` != 1 reports the weights raised to that power (renormalised) instead: over- or
    under-confident forecasts of the same outcomes.
    """
    weights = rng.dirichlet(np.ones(k), size=n)
    hit = (rng.random((n, 1)) > np.cumsum(weights, axis=1)).sum(axis=1)
    offsets = rng.uniform(2.0, 6.0, size=(n, k))
    offsets[np.arange(n), hit] = rng.uniform(0.0, 1.0, size=n)
    truth = np.zeros((n, T, 2))
    traj = np.zeros((n, k, T, 2))
    traj[..., 0] = offsets[:, :, None]
    shown = weights**sharpen
    return traj, shown / shown.sum(axis=1, keepdims=True), truth, hit


def mode_forecasts(traj, weights, truth):
    scores = score_requests(traj, weights, truth)
    ranked = rank_modes(weights)
    return ranked.confidence, ranked.mode == scores.hit_mode[ranked.request], scores


def test_the_hit_is_the_mode_of_least_ade():
    traj, weights, truth, hit = calibrated_requests(np.random.default_rng(0), 200, 4)
    np.testing.assert_array_equal(score_requests(traj, weights, truth).hit_mode, hit)


def test_a_calibrated_model_has_ece_near_zero_and_a_sharpened_one_does_not():
    rng = np.random.default_rng(1)
    n, k = 20_000, 5
    confidence, outcome, _ = mode_forecasts(*calibrated_requests(rng, n, k)[:3])
    result = reliability(confidence, outcome, descending=True)
    # each bin's frequency is a mean of ~n k / 15 Bernoulli outcomes: standard error <= 0.5 / sqrt(n k / 15)
    bound = 3 * 0.5 / math.sqrt(n * k / ECE_BINS)
    assert len(result.count) == ECE_BINS and result.count.sum() == n * k
    assert result.ece < bound
    assert np.all(np.abs(result.confidence - result.frequency) < 4 * 0.5 / np.sqrt(result.count))
    over, outcome, _ = mode_forecasts(*calibrated_requests(np.random.default_rng(1), n, k, sharpen=2.0)[:3])
    assert reliability(over, outcome).ece > 3 * bound


def reference_reliability(confidence, outcome, n_bins):
    """Equal-mass bins by rank, each boundary moved down to the start of the run of equal values it cuts."""
    pairs = sorted(zip(confidence.tolist(), outcome.tolist()))
    m = len(pairs)
    starts = {0}
    for j in range(1, n_bins):
        p = (j * m) // n_bins
        while p > 0 and pairs[p - 1][0] == pairs[p][0]:
            p -= 1
        starts.add(p)
    bounds = sorted(starts) + [m]
    bins = [pairs[a:b] for a, b in zip(bounds, bounds[1:]) if b > a]
    ece = sum(len(b) * abs(sum(c for c, _ in b) / len(b) - sum(o for _, o in b) / len(b)) for b in bins) / m
    return ece, [len(b) for b in bins]


@pytest.mark.parametrize("n_bins", [1, 4, 15])
def test_reliability_follows_the_reference_and_keeps_ties_together(n_bins):
    rng = np.random.default_rng(2)
    confidence = rng.integers(0, 8, size=301) / 7  # many ties
    outcome = rng.random(301) < confidence
    got = reliability(confidence, outcome, n_bins)
    ece, counts = reference_reliability(confidence, outcome, n_bins)
    assert got.ece == pytest.approx(ece, abs=1e-14)
    assert got.count.tolist() == counts
    perm = rng.permutation(301)
    assert reliability(confidence[perm], outcome[perm], n_bins).ece == pytest.approx(got.ece, abs=1e-15)


def test_mode_brier_by_hand():
    truth = np.zeros((1, T, 2))
    traj = np.zeros((1, 4, T, 2))
    traj[0, :, :, 0] = np.array([3.0, 0.5, 2.0, 1.0])[:, None]  # mode 1 is the hit
    uniform = per_request_metrics(traj, np.full((1, 4), 0.25), truth)["mode_brier"][0]
    assert uniform == pytest.approx(0.75**2 + 3 * 0.25**2)
    sure = per_request_metrics(traj, np.array([[0.0, 1.0, 0.0, 0.0]]), truth)["mode_brier"][0]
    wrong = per_request_metrics(traj, np.array([[1.0, 0.0, 0.0, 0.0]]), truth)["mode_brier"][0]
    assert sure == 0.0 and wrong == 2.0


def test_spearman_equals_scipy_with_ties():
    rng = np.random.default_rng(3)
    u = rng.integers(0, 10, size=500).astype(float)
    error = u + rng.normal(scale=3.0, size=500).round()
    assert spearman(u, error) == pytest.approx(spearmanr(u, error).statistic, abs=1e-13)
    assert spearman(u, -error) == pytest.approx(-spearman(u, error), abs=1e-15)
    assert math.isnan(spearman(np.ones(5), np.arange(5.0)))


# ---------------------------------------------------------------- energy score


def test_energy_score_of_a_point_mass_at_the_truth_is_zero():
    rng = np.random.default_rng(4)
    truth = rng.normal(size=(1, T, 2))
    traj = np.stack([truth[0], truth[0] + 3.0, truth[0] - 1.0])[None]
    assert per_request_metrics(traj, np.array([[1.0, 0.0, 0.0]]), truth)["energy_score"][0] == 0.0
    assert per_request_metrics(truth[:, None], np.ones((1, 1)), truth)["energy_score"][0] == 0.0


def test_energy_score_by_hand_for_two_modes():
    truth = np.zeros((1, T, 2))
    traj = np.zeros((1, 2, T, 2))
    traj[0, 0, :, 0], traj[0, 1, :, 0] = 1.0, -1.0  # each 1 m off at every step: ||x - y|| = 5 m, ||x - x'|| = 10 m
    es = per_request_metrics(traj, np.array([[0.5, 0.5]]), truth)["energy_score"][0]
    assert es == pytest.approx(5.0 - 0.5 * 10.0 * 2 * 0.25)  # 2.5 m: the spread halves the error term


def test_energy_score_follows_the_reference_with_padded_modes():
    rng = np.random.default_rng(5)
    n, k = 40, 6
    truth = rng.normal(size=(n, T, 2))
    traj = truth[:, None] + rng.normal(scale=2.0, size=(n, k, T, 2))
    mask = rng.random((n, k)) < 0.7
    mask[:, 0] = True
    weights = np.where(mask, rng.dirichlet(np.ones(k), size=n), 0.0)
    weights /= weights.sum(axis=1, keepdims=True)
    got = per_request_metrics(traj, weights, truth, mask)["energy_score"]
    for i in range(n):
        modes = [traj[i, j] for j in range(k) if mask[i, j]]
        want = reference_energy_score(modes, [weights[i, j] for j in range(k) if mask[i, j]], truth[i])
        assert got[i] == pytest.approx(want, rel=1e-12, abs=1e-12)
    np.testing.assert_array_equal(mode_spread(traj, weights, ~mask)[:3], mode_spread(traj[:3], weights[:3], ~mask[:3]))


def test_energy_score_is_least_in_expectation_for_the_true_distribution():
    rng = np.random.default_rng(6)
    atoms = rng.normal(scale=2.0, size=(3, T, 2))
    p = np.array([0.6, 0.3, 0.1])
    draws = rng.choice(3, size=4000, p=p)
    truth = atoms[draws] + rng.normal(scale=0.3, size=(4000, T, 2))

    def mean_es(traj, weights):
        n = truth.shape[0]
        return per_request_metrics(np.broadcast_to(traj, (n, *traj.shape)), np.broadcast_to(weights, (n, len(weights))),
                                   truth)["energy_score"].mean()

    best = mean_es(atoms, p)
    for other in (np.array([1 / 3, 1 / 3, 1 / 3]), np.array([0.9, 0.05, 0.05]), np.array([0.3, 0.6, 0.1])):
        assert mean_es(atoms, other) > best
    assert mean_es(atoms[:1], np.ones(1)) > best  # the most likely mode alone
    assert mean_es(atoms + 0.5, p) > best  # the right weights on shifted modes


# ---------------------------------------------------------------- OOD PR-AUC


def reference_pr_auc(uncertainty, is_ood):
    """Thresholds at each distinct U, descending: sum of (recall gain) x precision."""
    positives = sum(bool(o) for o in is_ood)
    area, last_recall = 0.0, 0.0
    for threshold in sorted(set(uncertainty.tolist()), reverse=True):
        flagged = [bool(o) for u, o in zip(uncertainty, is_ood) if u >= threshold]
        recall = sum(flagged) / positives
        area += (recall - last_recall) * sum(flagged) / len(flagged)
        last_recall = recall
    return area


def test_ood_pr_auc_follows_the_reference_and_reads_as_expected():
    rng = np.random.default_rng(7)
    for _ in range(20):
        u = rng.integers(0, 12, size=200).astype(float)
        is_ood = rng.random(200) < 0.2 + u / 30
        assert ood_pr_auc(u, is_ood) == pytest.approx(reference_pr_auc(u, is_ood), abs=1e-13)
    labels = np.array([False] * 7 + [True] * 3)
    assert ood_pr_auc(labels.astype(float), labels) == 1.0  # a perfect detector
    assert ood_pr_auc(np.zeros(10), labels) == pytest.approx(0.3)  # one threshold: the share shifted
    assert math.isnan(ood_pr_auc(np.arange(4.0), np.zeros(4, dtype=bool)))
