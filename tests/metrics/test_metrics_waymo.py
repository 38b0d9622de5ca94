"""Waymo's speed-scaled miss rate and (soft) mAP: hand cases (some from the facts of Waymo's own test file,
``motion_metrics_test.cc``) and a slow reference written from the definitions in docs/metrics.md."""

import math

import numpy as np
import pytest
from _metrics_reference import reference_heading, reference_speed_scale, reference_waymo_match

from benchmark.metrics import (
    MAP_BUCKETS,
    TRAJECTORY_TYPES,
    WAYMO,
    WaymoConfig,
    average_precision,
    map_samples,
    mean_average_precision,
    mode_matches,
    per_request_metrics,
    rank_modes,
    speed_scale,
    trajectory_types,
)
from benchmark.metrics.waymo import path_heading

T = 25
THREE_S, FIVE_S = WAYMO.horizons


@pytest.mark.parametrize(("speed", "scale"), [(0.0, 0.5), (1.4, 0.5), (6.2, 0.75), (11.0, 1.0), (30.0, 1.0)])
def test_speed_scale_is_half_below_1_4_and_one_above_11_linear_between(speed, scale):
    assert speed_scale(np.array([speed]))[0] == pytest.approx(scale, abs=1e-15)


def straight_truth(speed_mps, heading=0.0, t=T):
    """Constant speed along ``heading`` from the origin: position (i + 1) * 0.2 s * speed."""
    distance = speed_mps * 0.2 * np.arange(1, t + 1)
    return np.stack([distance * math.cos(heading), distance * math.sin(heading)], axis=1)


def one_mode_at(truth, step, offset):
    """A single mode equal to the truth except at 1-based ``step``, where it is moved by ``offset``."""
    mode = truth.copy()
    mode[step - 1] += offset
    return mode[None, None]


@pytest.mark.parametrize(("offset", "hit"), [
    ((-0.708, 0.708), False),  # 1.0013 m across the 45 degree path: outside the 1 m lateral bound
    ((-0.706, 0.706), True),  # 0.9984 m across
    ((1.415, 1.415), False),  # 2.0011 m along: outside the 2 m longitudinal bound
    ((1.414, 1.414), True),  # 1.9997 m along
])
def test_lateral_and_longitudinal_bounds_at_3s_along_a_diagonal_path(offset, hit):
    # Waymo's ComputeMissRateLateral/Longitudinal cases: heading 45 degrees, fast (scale 1), 1 m / 2 m bounds
    truth = straight_truth(14.0, heading=math.pi / 4)
    match = mode_matches(one_mode_at(truth, 15, offset), truth[None], THREE_S)
    assert bool(match[0, 0]) is hit
    miss = per_request_metrics(one_mode_at(truth, 15, offset), np.ones((1, 1)), truth[None])["waymo_miss_rate_3s"]
    assert miss[0] == (0.0 if hit else 1.0)


@pytest.mark.parametrize(("speed", "hit"), [(10.0, True), (0.0, False), (1.9999, False), (2.001, True)])
def test_lateral_threshold_scales_with_the_initial_speed(speed, hit):
    # Waymo's ComputeVelocityScalingLatitudinal: 0.75 m across, scale 0.5 .. 1 between 1 and 3 m/s
    config = WaymoConfig(speed_lower_mps=1.0, speed_upper_mps=3.0)
    truth = straight_truth(speed, heading=math.pi)
    match = mode_matches(one_mode_at(truth, 15, (0.0, 0.75)), truth[None], THREE_S, config=config)
    assert bool(match[0, 0]) is hit


def test_the_thresholds_at_5s_are_1_8_and_3_6_metres_at_full_speed():
    truth = straight_truth(12.0)
    for offset, hit in (((0.0, 1.79), True), ((0.0, 1.81), False), ((3.59, 0.0), True), ((-3.61, 0.0), False)):
        assert bool(mode_matches(one_mode_at(truth, 25, offset), truth[None], FIVE_S)[0, 0]) is hit, offset


def test_a_standing_vehicle_keeps_its_heading_through_tracking_jitter():
    truth = straight_truth(8.0)[:5]
    truth = np.concatenate([truth, truth[-1] + np.random.default_rng(0).normal(scale=0.02, size=(20, 2))])
    assert path_heading(truth[None], 24)[0] == pytest.approx(0.0, abs=0.05)  # the direction it came from
    assert path_heading(np.zeros((1, T, 2)), 24)[0] == 0.0  # never moved: the current heading


def random_paths(rng, n):
    """Ground truths with varied speeds, turns and stops."""
    speed = rng.choice([0.0, 0.3, 1.0, 2.5, 6.0, 15.0], size=n) * rng.uniform(0.7, 1.3, size=n)
    turn = rng.uniform(-0.25, 0.25, size=n) * rng.choice([0, 1], size=n)
    heading = np.cumsum(np.broadcast_to(turn[:, None], (n, T)), axis=1)
    step = speed[:, None, None] * 0.2 * np.stack([np.cos(heading), np.sin(heading)], axis=2)
    return np.cumsum(step, axis=1) + rng.normal(scale=0.03, size=(n, T, 2))


def test_matches_follow_the_slow_reference_on_random_paths():
    rng = np.random.default_rng(3)
    n, k = 300, 4
    truth = random_paths(rng, n)
    traj = truth[:, None] + rng.normal(scale=1.5, size=(n, k, T, 2))
    for h in WAYMO.horizons:
        got = mode_matches(traj, truth, h)
        want = np.array([[reference_waymo_match(traj[i, j], truth[i], h.steps, h.lateral_m, h.longitudinal_m)
                          for j in range(k)] for i in range(n)])
        assert 0.1 < want.mean() < 0.9  # both outcomes occur
        np.testing.assert_array_equal(got, want)
    assert [path_heading(truth, 14)[i] for i in range(5)] == pytest.approx(
        [reference_heading(truth[i], 14) for i in range(5)], abs=1e-12)
    assert speed_scale(np.array([3.0]))[0] == pytest.approx(reference_speed_scale(3.0))


@pytest.mark.parametrize(("name", "path"), [
    ("stationary", np.zeros((T, 2))),
    ("straight", straight_truth(10.0)),
    ("straight_left", np.stack([np.linspace(2, 50, T), np.minimum(np.arange(T), 10) * 0.4], axis=1)),
    ("straight_right", np.stack([np.linspace(2, 50, T), -np.minimum(np.arange(T), 10) * 0.4], axis=1)),
    ("left_turn", np.stack([10 * np.sin(np.linspace(0.1, 1.5, T)), 10 - 10 * np.cos(np.linspace(0.1, 1.5, T))], 1)),
    ("right_turn", np.stack([10 * np.sin(np.linspace(0.1, 1.5, T)), 10 * np.cos(np.linspace(0.1, 1.5, T)) - 10], 1)),
    ("left_u_turn", np.stack([5 * np.sin(np.linspace(0.2, 3.4, T)), 5 - 5 * np.cos(np.linspace(0.2, 3.4, T))], 1)),
    ("right_u_turn", np.stack([5 * np.sin(np.linspace(0.2, 3.4, T)), 5 * np.cos(np.linspace(0.2, 3.4, T)) - 5], 1)),
])
def test_trajectory_types_classify_hand_made_paths(name, path):
    assert TRAJECTORY_TYPES[trajectory_types(path[None])[0]] == name


# ---------------------------------------------------------------- average precision and mAP


def reference_average_precision(samples, n_truth):
    """Waymo's ComputeMeanAveragePrecision: sort (false positives first on ties), walk the PR curve backwards."""
    ordered = sorted(samples, key=lambda s: (-s[0], s[1]))
    curve, tp = [], 0
    for i, (_, is_tp) in enumerate(ordered):
        tp += is_tp
        curve.append((tp / n_truth, tp / (i + 1)))
    if not curve:
        return 0.0
    highest, area = curve[-1], 0.0
    for recall, precision in reversed(curve):
        if precision > highest[1]:
            area += highest[1] * (highest[0] - recall)
            highest = (recall, precision)
    return area + highest[0] * highest[1]


def ap_of(samples, n_truth):
    ordered = sorted(samples, key=lambda s: -s[0])
    return average_precision(np.array([s[1] for s in ordered]), np.array([s[0] for s in ordered]), n_truth)


def test_average_precision_of_waymos_two_cases():
    # ComputeMeanAveragePrecision and its EqualConfidences variant in motion_metrics_test.cc
    samples = [(.3, True), (.7, True), (.4, False), (.8, True), (.5, False), (.2, False)]
    assert ap_of(samples, 4) == pytest.approx(0.65, abs=1e-12)
    tied = [(.8, True), (.5, False), (.5, True), (.5, True), (.5, False), (.5, False)]
    assert ap_of(tied, 6) == pytest.approx(1 / 3, abs=1e-12)


def test_average_precision_follows_the_reference_with_ties():
    rng = np.random.default_rng(4)
    for _ in range(50):
        m = int(rng.integers(1, 40))
        samples = [(float(c), bool(t)) for c, t in zip(rng.integers(0, 6, m) / 5, rng.random(m) < 0.4)]
        n_truth = sum(t for _, t in samples) + int(rng.integers(0, 3))
        if n_truth:
            assert ap_of(samples, n_truth) == pytest.approx(reference_average_precision(samples, n_truth), abs=1e-12)


def test_a_duplicate_counts_against_map_and_not_against_soft_map():
    truth = np.stack([straight_truth(10.0)] * 2)  # both requests in the straight bucket
    weights = np.array([[0.7, 0.3], [0.2, 0.8]])
    types = trajectory_types(truth)

    def maps(matches):
        samples = map_samples(rank_modes(weights), np.array(matches), weights, types)
        return mean_average_precision(samples).value, mean_average_precision(samples, soft=True).value

    # ranked: 0.8 miss, 0.7 hit, 0.3 (duplicate hit or miss), 0.2 hit; precision at the two hits 1/2 and 2/4
    assert maps([[True, True], [True, False]]) == pytest.approx((0.5, 2 / 3))  # soft: the duplicate is left out
    assert maps([[True, False], [True, False]]) == pytest.approx((0.5, 0.5))  # a plain miss counts in both


def reference_map(traj, weights, truth, horizon, soft):
    """A loop per request: flags in descending weight, then per bucket Waymo's AP, mean over buckets."""
    buckets = {}
    for i in range(len(truth)):
        name = TRAJECTORY_TYPES[trajectory_types(truth[i][None])[0]]
        name = "right_turn" if name == "right_u_turn" else name
        samples, found = buckets.setdefault(name, ([], [0]))
        found[0] += 1
        already = False
        for k in sorted(range(len(weights[i])), key=lambda k: -weights[i][k]):
            hit = reference_waymo_match(traj[i, k], truth[i], horizon.steps, horizon.lateral_m, horizon.longitudinal_m)
            if soft and hit and already:
                continue
            samples.append((float(weights[i][k]), hit and not already))
            already |= hit
    aps = {b: reference_average_precision(s, n[0]) for b, (s, n) in buckets.items()}
    return float(np.mean(list(aps.values()))), {b: (n[0], aps[b]) for b, (_, n) in buckets.items()}


@pytest.mark.parametrize("soft", [False, True], ids=["map", "soft-map"])
def test_map_follows_the_reference_on_random_inputs(soft):
    rng = np.random.default_rng(5)
    n, k = 120, 5
    truth = random_paths(rng, n)
    traj = truth[:, None] + rng.normal(scale=1.2, size=(n, k, T, 2))
    weights = rng.dirichlet(np.ones(k), size=n).round(1)  # many ties, within and across requests
    weights /= weights.sum(axis=1, keepdims=True)
    types = trajectory_types(truth)
    assert len(set(types)) >= 3
    for h in WAYMO.horizons:
        got = mean_average_precision(map_samples(rank_modes(weights), mode_matches(traj, truth, h), weights, types),
                                     soft=soft)
        value, buckets = reference_map(traj, weights, truth, h, soft)
        assert got.value == pytest.approx(value, abs=1e-12)
        assert set(got.buckets) == set(buckets) <= set(MAP_BUCKETS)
        for name, (count, ap) in buckets.items():
            assert got.buckets[name][0] == count and got.buckets[name][1] == pytest.approx(ap, abs=1e-12)


def test_map_of_a_subset_equals_map_of_its_requests_alone():
    rng = np.random.default_rng(6)
    n, k = 80, 3
    truth = random_paths(rng, n)
    traj = truth[:, None] + rng.normal(scale=1.0, size=(n, k, T, 2))
    weights = rng.dirichlet(np.ones(k), size=n)
    rows = rng.random(n) < 0.5
    whole = map_samples(rank_modes(weights), mode_matches(traj, truth, FIVE_S), weights, trajectory_types(truth))
    alone = map_samples(rank_modes(weights[rows]), mode_matches(traj[rows], truth[rows], FIVE_S), weights[rows],
                        trajectory_types(truth[rows]))
    assert mean_average_precision(whole, rows).value == pytest.approx(mean_average_precision(alone).value, abs=1e-14)
