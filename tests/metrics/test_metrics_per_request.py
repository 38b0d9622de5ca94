import math
import warnings

import numpy as np
import pytest
from _metrics_reference import LOG_2PI, reference_metrics

from benchmark.metrics import (
    EXTENSION_METRICS,
    LOWER_IS_BETTER,
    OFFICIAL_METRICS,
    MetricInputError,
    ade,
    displacement_errors,
    fde,
    metric_names,
    per_request_metrics,
)

T = 25


def random_inputs(rng, n=40, k=5, t=T, dtype=np.float32):
    """Trajectories on a coarse grid (ties in errors), Dirichlet weights with some exact zeros and ties."""
    truth = rng.normal(scale=3.0, size=(n, t, 2)).round(1)
    traj = truth[:, None] + rng.choice([-1.5, -0.5, 0.0, 0.5, 1.0], size=(n, k, t, 2))
    weights = rng.dirichlet(np.ones(k), size=n)
    weights[::7] = np.full(k, 1.0 / k)  # tied weights
    if k > 1:
        weights[1::5, 0] = 0.0  # zero weights
        weights[1::5] /= weights[1::5].sum(axis=1, keepdims=True)
    return traj.astype(dtype), weights.astype(dtype), truth.astype(dtype)


def scored(traj, weights, truth, mask=None, **kw):
    return per_request_metrics(traj, weights, truth, mask, **kw)


def single(traj, weights, truth, mask=None):
    """Scores one request given as (K, T, 2), (K,), (T, 2)."""
    values = scored(np.asarray(traj)[None], np.asarray(weights, dtype=float)[None], np.asarray(truth)[None],
                    None if mask is None else np.asarray(mask)[None])
    return {name: float(v[0]) for name, v in values.items()}


# ---------------------------------------------------------------- hand-computed cases


def test_constant_offset_of_one_one_gives_sqrt2_everywhere():
    truth = np.cumsum(np.ones((T, 2)), axis=0)
    traj = np.stack([truth + 1.0, truth + 1.0])
    m = single(traj, [0.3, 0.7], truth)
    for name in ("min_ade", "min_fde", "avg_ade", "avg_fde", "top1_ade", "top1_fde", "weighted_ade", "weighted_fde"):
        assert m[name] == pytest.approx(math.sqrt(2), abs=1e-15), name
    for h in range(1, 6):
        assert m[f"min_ade_{h}s"] == pytest.approx(math.sqrt(2), abs=1e-15)
        assert m[f"min_fde_{h}s"] == pytest.approx(math.sqrt(2), abs=1e-15)
    # every step is off by |(1, 1)|^2 = 2: cNLL = -log sum_k w_k exp(-T) = T
    assert m["cnll"] == pytest.approx(T, rel=1e-15)
    assert m["log_likelihood"] == pytest.approx(-T - T * LOG_2PI, rel=1e-15)
    assert m["miss_rate_2m"] == 0.0


def test_perfect_mode_with_weight_one_gives_cnll_exactly_zero():
    truth = np.arange(2 * T, dtype=float).reshape(T, 2)
    traj = np.stack([truth, truth + 10.0])
    m = single(traj, [1.0, 0.0], truth)
    assert m["cnll"] == 0.0 and not math.copysign(1.0, m["cnll"]) < 0  # +0.0, not -0.0
    assert m["log_likelihood"] == pytest.approx(-T * LOG_2PI, rel=1e-15)
    assert m["min_ade"] == m["top1_ade"] == m["weighted_ade"] == 0.0
    assert m["brier_min_fde"] == 0.0
    assert m["avg_fde"] == pytest.approx(math.sqrt(200) / 2)


def test_zero_weights_are_legal_and_raise_no_warning():
    truth = np.zeros((T, 2))
    traj = np.stack([truth + [1.0, 0.0], truth + [0.0, 1.0], truth])  # exact mode has weight 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = single(traj, [0.5, 0.5, 0.0], truth)
    # both weighted modes are 1 m off at every step: -log(0.5 e^{-T/2} + 0.5 e^{-T/2}) = T / 2
    assert m["cnll"] == pytest.approx(T / 2, rel=1e-14)
    assert m["min_ade"] == 0.0  # min and avg ignore weights: the zero-weight mode still counts
    assert m["avg_ade"] == pytest.approx(2 / 3)
    assert m["top1_ade"] == 1.0


def test_tied_weights_top1_picks_the_lowest_mode_index():
    truth = np.zeros((T, 2))
    traj = np.stack([truth + [3.0, 0.0], truth + [1.0, 0.0], truth + [2.0, 0.0]])
    assert single(traj, [0.2, 0.4, 0.4], truth)["top1_ade"] == 1.0
    assert single(traj, [0.4, 0.4, 0.2], truth)["top1_ade"] == 3.0
    # the masked mode 0 holds the largest weight but cannot be top1; modes 1 and 2 tie -> mode 1
    assert single(traj, [0.9, 0.05, 0.05], truth, mask=[False, True, True])["top1_fde"] == 1.0


def test_brier_uses_the_weight_of_the_min_fde_mode():
    truth = np.zeros((T, 2))
    traj = np.stack([truth + [2.5, 0.0], truth + [0.5, 0.0], truth + [0.5, 0.0]])
    m = single(traj, [0.6, 0.3, 0.1], truth)
    assert m["brier_min_fde"] == pytest.approx(0.5 + (1 - 0.3) ** 2)  # FDE tie: mode 1, the lower index


def test_miss_rate_counts_min_fde_strictly_above_two_metres():
    truth = np.zeros((T, 2))
    at = single(np.stack([truth + [2.0, 0.0], truth + [3.0, 0.0]]), [0.5, 0.5], truth)
    beyond = single(np.stack([truth + [2.0 + 1e-9, 0.0], truth + [3.0, 0.0]]), [0.5, 0.5], truth)
    assert (at["min_fde"], at["miss_rate_2m"]) == (2.0, 0.0)
    assert beyond["miss_rate_2m"] == 1.0


def test_per_horizon_errors_of_a_linearly_growing_offset():
    truth = np.zeros((T, 2))
    offset = np.zeros((T, 2))
    offset[:, 1] = np.arange(1, T + 1)  # at step t (1-based) the mode is t metres off
    traj = np.stack([truth + offset, truth + 2 * offset])
    m = single(traj, [0.5, 0.5], truth)
    for h in range(1, 6):
        steps = 5 * h
        assert m[f"min_ade_{h}s"] == pytest.approx((steps + 1) / 2, rel=1e-15)
        assert m[f"min_fde_{h}s"] == float(steps)
    assert m["min_ade_5s"] == m["min_ade"] and m["min_fde_5s"] == m["min_fde"]


def test_a_single_mode_k1():
    rng = np.random.default_rng(5)
    truth = rng.normal(size=(T, 2))
    traj = truth[None] + rng.normal(size=(1, T, 2))
    m = single(traj, [1.0], truth)
    d = np.linalg.norm(traj[0] - truth, axis=-1)
    for name in ("min_ade", "avg_ade", "top1_ade", "weighted_ade"):
        assert m[name] == pytest.approx(d.mean(), rel=1e-14)
    assert m["cnll"] == pytest.approx(0.5 * np.sum(d**2), rel=1e-14)


def test_twenty_five_modes_k25_matches_the_reference():
    traj, weights, truth = random_inputs(np.random.default_rng(6), n=9, k=25)
    got = scored(traj, weights, truth)
    want = reference_metrics(traj, weights, truth)
    for name in want:
        np.testing.assert_allclose(got[name], want[name], rtol=1e-12, atol=1e-12, err_msg=name)


def test_padded_modes_with_huge_or_nan_errors_change_nothing():
    rng = np.random.default_rng(7)
    n, k_max = 30, 6
    traj, weights, truth = random_inputs(rng, n=n, k=k_max, dtype=np.float64)
    counts = rng.integers(1, k_max + 1, size=n)
    mask = np.arange(k_max)[None] < counts[:, None]
    padded_traj = traj.copy()
    padded_traj[~mask] = 1e6
    padded_traj[~mask & (np.arange(k_max)[None] % 2 == 0)] = np.nan
    padded_w = np.where(mask, weights, 0.0)
    padded_w[padded_w.sum(axis=1) == 0, 0] = 1.0
    padded_w /= padded_w.sum(axis=1, keepdims=True)
    padded_w[~mask] = 0.9  # nonsense weights on padding must not matter either
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = scored(padded_traj, padded_w, truth, mask)
    for i in range(n):
        kept = slice(0, counts[i])
        w_i = padded_w[i, kept]
        alone = single(traj[i, kept], w_i, truth[i])
        for name, value in alone.items():
            assert got[name][i] == pytest.approx(value, rel=1e-13, abs=1e-13), (i, name)


def test_an_all_true_mask_equals_no_mask():
    traj, weights, truth = random_inputs(np.random.default_rng(8))
    a = scored(traj, weights, truth, np.ones(weights.shape, dtype=bool))
    b = scored(traj, weights, truth)
    for name in b:
        np.testing.assert_array_equal(a[name], b[name])


# ---------------------------------------------------------------- against the slow reference


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("with_mask", [False, True], ids=["all-modes", "variable-K"])
def test_matches_the_slow_reference_on_random_inputs(seed, with_mask):
    rng = np.random.default_rng(seed)
    traj, weights, truth = random_inputs(rng, n=60, k=5)
    mask = None
    if with_mask:
        mask = rng.random(weights.shape) < 0.7
        mask[np.arange(60), rng.integers(0, 5, 60)] = True
    got = scored(traj, weights, truth, mask, chunk_size=16)
    want = reference_metrics(traj, weights, truth, mask)
    assert list(got) == list(metric_names(T))
    for name in want:
        np.testing.assert_allclose(got[name], want[name], rtol=1e-12, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("t", [1, 3, 12, 30])
def test_other_horizon_lengths_keep_only_the_horizons_that_fit(t):
    traj, weights, truth = random_inputs(np.random.default_rng(t), n=11, k=3, t=t)
    got = scored(traj, weights, truth)
    want = reference_metrics(traj, weights, truth)
    assert set(got) == set(want)
    assert ("min_ade_2s" in got) == (t >= 10)
    for name in want:
        np.testing.assert_allclose(got[name], want[name], rtol=1e-12, atol=1e-12, err_msg=name)


def test_per_mode_pieces_match_numpy_norm():
    traj, _, truth = random_inputs(np.random.default_rng(9), n=7, k=4)
    d = np.linalg.norm(traj.astype(np.float64) - truth.astype(np.float64)[:, None], axis=-1)
    np.testing.assert_array_equal(displacement_errors(traj, truth), d)
    np.testing.assert_allclose(ade(traj, truth), d.mean(axis=-1), rtol=1e-15)
    np.testing.assert_array_equal(fde(traj, truth), d[..., -1])


# ---------------------------------------------------------------- properties


def test_request_order_does_not_matter():
    rng = np.random.default_rng(10)
    traj, weights, truth = random_inputs(rng, n=50)
    perm = rng.permutation(50)
    a = scored(traj, weights, truth)
    b = scored(traj[perm], weights[perm], truth[perm])
    for name in a:
        np.testing.assert_array_equal(a[name][perm], b[name])


def test_mode_order_does_not_matter_when_weights_move_with_modes():
    rng = np.random.default_rng(11)
    n, k = 40, 5
    truth = rng.normal(size=(n, T, 2))
    traj = truth[:, None] + rng.normal(size=(n, k, T, 2))  # continuous: no ties to break
    weights = rng.dirichlet(np.ones(k), size=n)
    perm = np.argsort(rng.random((n, k)), axis=1)
    a = scored(traj, weights, truth)
    b = scored(np.take_along_axis(traj, perm[:, :, None, None], 1), np.take_along_axis(weights, perm, 1), truth)
    for name in a:
        np.testing.assert_allclose(a[name], b[name], rtol=1e-13, atol=1e-13, err_msg=name)


@pytest.mark.parametrize("workers", [1, 2])
def test_chunked_equals_whole_bit_for_bit(workers):
    rng = np.random.default_rng(12)
    traj, weights, truth = random_inputs(rng, n=53)
    mask = rng.random(weights.shape) < 0.8
    mask[:, 0] = True
    whole = scored(traj, weights, truth, mask, chunk_size=1_000_000)
    chunked = scored(traj, weights, truth, mask, chunk_size=7, workers=workers)
    for name in whole:
        np.testing.assert_array_equal(whole[name], chunked[name], err_msg=name)


def test_float32_inputs_are_scored_in_float64():
    traj, weights, truth = random_inputs(np.random.default_rng(13))
    a = scored(traj, weights, truth)
    b = scored(traj.astype(np.float64), weights.astype(np.float64), truth.astype(np.float64))
    for name in a:
        assert a[name].dtype == np.float64
        np.testing.assert_array_equal(a[name], b[name])


def test_no_requests_give_empty_arrays():
    got = per_request_metrics(np.zeros((0, 3, T, 2)), np.zeros((0, 3)), np.zeros((0, T, 2)))
    assert set(got) == set(metric_names(T)) and all(v.shape == (0,) for v in got.values())


def test_constants_name_every_metric_once_with_its_direction():
    assert OFFICIAL_METRICS[:2] == ("min_ade", "min_fde") and len(OFFICIAL_METRICS) == 10
    assert set(OFFICIAL_METRICS) | set(EXTENSION_METRICS) == set(metric_names(T))
    assert LOWER_IS_BETTER["cnll"] and not LOWER_IS_BETTER["log_likelihood"]
    assert sum(not v for v in LOWER_IS_BETTER.values()) == 1
    with pytest.raises(TypeError):
        LOWER_IS_BETTER["cnll"] = False  # read-only


# ---------------------------------------------------------------- bad input


def test_mismatched_shapes_are_named():
    traj, weights, truth = random_inputs(np.random.default_rng(14), n=4)
    with pytest.raises(MetricInputError, match=r"trajectories must have shape \(N, K, T, 2\); got \(4, 5, 25\)"):
        per_request_metrics(traj[..., 0], weights, truth)
    with pytest.raises(MetricInputError, match=r"ground_truth must have shape \(N, T, 2\) = \(4, 25, 2\)"):
        per_request_metrics(traj, weights, truth[:, :20])
    with pytest.raises(MetricInputError, match=r"weights must have shape \(N, K\) = \(4, 5\).*got \(4, 4\)"):
        per_request_metrics(traj, weights[:, :4], truth)
    with pytest.raises(MetricInputError, match="mode_mask must be a bool array"):
        per_request_metrics(traj, weights, truth, np.ones((4, 5)))
    with pytest.raises(MetricInputError, match="chunk_size must be a positive integer"):
        per_request_metrics(traj, weights, truth, chunk_size=0)


def test_a_request_without_any_valid_mode_is_rejected_by_index():
    traj, weights, truth = random_inputs(np.random.default_rng(15), n=6)
    mask = np.ones(weights.shape, dtype=bool)
    mask[[2, 4]] = False
    with pytest.raises(MetricInputError, match=r"2 have none \(index 2, 4\)"):
        per_request_metrics(traj, weights, truth, mask)
