import numpy as np
import pytest

from benchmark.metrics import (
    Interval,
    MetricInputError,
    iter_resample_counts,
    paired_bootstrap,
    r_auc,
    scene_bootstrap,
    scene_codes,
)


def scenes(rng, n_scenes=30, per_scene=(1, 9)):
    """Scene ids (strings), and per-request values correlated within each scene."""
    sizes = rng.integers(per_scene[0], per_scene[1], size=n_scenes)
    ids = np.repeat(np.array([f"scene-{i:03d}" for i in range(n_scenes)]), sizes)
    level = np.repeat(rng.gamma(2.0, size=n_scenes), sizes)
    errors = level + rng.gamma(1.0, size=ids.size)
    uncertainty = np.round(level + rng.normal(scale=0.5, size=ids.size), 1)  # ties in U
    return ids, errors, uncertainty


def explicit_replicates(ids, values, uncertainty, seed, n_resamples):
    """Means and R-AUCs of explicitly duplicated resamples, drawn as the bootstrap documents."""
    codes, n_scenes = scene_codes(ids)
    rng = np.random.default_rng(seed)
    means, aucs = [], []
    for counts in iter_resample_counts(n_scenes, n_resamples, rng):
        for scene_counts in counts:
            c = scene_counts[codes]
            means.append(np.repeat(values, c).mean())
            aucs.append(r_auc(np.repeat(values, c), np.repeat(uncertainty, c)))
    return np.array(means), np.array(aucs)


@pytest.mark.parametrize("tied_u", [True, False], ids=["tied-U", "distinct-U"])
def test_replicates_equal_explicitly_duplicated_resamples(tied_u):
    ids, errors, uncertainty = scenes(np.random.default_rng(0))
    if not tied_u:
        uncertainty = uncertainty + np.random.default_rng(1).random(uncertainty.size) * 1e-3
    result = scene_bootstrap(ids, means={"e": errors}, r_auc_errors={"e": errors}, uncertainty=uncertainty,
                             n_resamples=60, seed=3)
    means, aucs = explicit_replicates(ids, errors, uncertainty, seed=3, n_resamples=60)
    np.testing.assert_allclose(result.means["e"].replicates, means, rtol=1e-12)
    np.testing.assert_allclose(result.r_auc["e"].replicates, aucs, rtol=1e-12)


def test_a_resample_draws_whole_scenes():
    codes, n_scenes = scene_codes(np.array(["b", "a", "b", "c"]))
    np.testing.assert_array_equal(codes, [1, 0, 1, 2])
    counts = np.vstack(list(iter_resample_counts(n_scenes, 50, np.random.default_rng(0))))
    assert counts.shape == (50, 3) and (counts.sum(axis=1) == 3).all()


def test_intervals_contain_the_estimate_and_are_reproducible():
    ids, errors, uncertainty = scenes(np.random.default_rng(1), n_scenes=80)
    kwargs = dict(means={"e": errors, "u": uncertainty}, r_auc_errors={"e": errors}, uncertainty=uncertainty,
                  n_resamples=300)
    a = scene_bootstrap(ids, seed=7, **kwargs)
    b = scene_bootstrap(ids, seed=7, **kwargs)
    c = scene_bootstrap(ids, seed=8, **kwargs)
    for estimate in (*a.means.values(), *a.r_auc.values()):
        assert estimate.estimate in estimate.interval
        assert estimate.interval.low < estimate.interval.high
    assert a.means["e"].estimate == pytest.approx(errors.mean())
    assert a.r_auc["e"].estimate == r_auc(errors, uncertainty)
    np.testing.assert_array_equal(a.r_auc["e"].replicates, b.r_auc["e"].replicates)
    assert a.means["e"].interval == b.means["e"].interval
    assert not np.array_equal(a.means["e"].replicates, c.means["e"].replicates)
    assert (a.seed, a.n_resamples, a.confidence, a.n_scenes) == (7, 300, 0.95, 80)


def test_resampling_scenes_widens_intervals_of_correlated_requests():
    ids, errors, _ = scenes(np.random.default_rng(2), n_scenes=60, per_scene=(8, 12))
    by_scene = scene_bootstrap(ids, means={"e": errors}, n_resamples=400, seed=1).means["e"]
    by_request = scene_bootstrap(np.arange(ids.size), means={"e": errors}, n_resamples=400, seed=1).means["e"]
    assert by_scene.std_error > 1.5 * by_request.std_error


def test_a_higher_confidence_gives_a_wider_interval():
    ids, errors, _ = scenes(np.random.default_rng(3))
    narrow = scene_bootstrap(ids, means={"e": errors}, confidence=0.5, seed=0).means["e"].interval
    wide = scene_bootstrap(ids, means={"e": errors}, confidence=0.99, seed=0).means["e"].interval
    assert wide.low < narrow.low < narrow.high < wide.high


def test_a_generator_is_consumed_and_no_seed_recorded():
    ids, errors, _ = scenes(np.random.default_rng(4))
    rng = np.random.default_rng(5)
    first = scene_bootstrap(ids, means={"e": errors}, n_resamples=20, seed=rng)
    second = scene_bootstrap(ids, means={"e": errors}, n_resamples=20, seed=rng)
    assert first.seed is None
    assert not np.array_equal(first.means["e"].replicates, second.means["e"].replicates)


# ---------------------------------------------------------------- paired


@pytest.mark.parametrize("statistic", ["mean", "r_auc"])
def test_a_submission_against_itself_differs_by_exactly_zero(statistic):
    ids, errors, uncertainty = scenes(np.random.default_rng(6))
    result = paired_bootstrap(errors, errors, ids, statistic=statistic, uncertainty_a=uncertainty,
                              n_resamples=200, seed=0)
    assert result.difference == 0.0
    assert result.interval == Interval(0.0, 0.0)
    assert result.p_value == 1.0
    assert (result.replicates == 0.0).all()


def test_paired_differences_use_the_same_scenes_for_both():
    ids, errors, uncertainty = scenes(np.random.default_rng(7))
    other = errors * 0.8 + 0.1
    u_other = np.round(uncertainty * 0.5, 1)
    paired = paired_bootstrap(errors, other, ids, statistic="r_auc", uncertainty_a=uncertainty,
                              uncertainty_b=u_other, n_resamples=100, seed=4)
    a = scene_bootstrap(ids, r_auc_errors={"x": errors}, uncertainty=uncertainty, n_resamples=100, seed=4)
    b = scene_bootstrap(ids, r_auc_errors={"x": other}, uncertainty=u_other, n_resamples=100, seed=4)
    np.testing.assert_allclose(paired.replicates, a.r_auc["x"].replicates - b.r_auc["x"].replicates, rtol=1e-12)
    assert paired.difference == pytest.approx(r_auc(errors, uncertainty) - r_auc(other, u_other))


def test_a_clear_improvement_is_significant_and_noise_is_not():
    rng = np.random.default_rng(8)
    ids, errors, _ = scenes(rng, n_scenes=100)
    better = paired_bootstrap(errors + 0.5, errors, ids, n_resamples=500, seed=1)
    assert better.difference == pytest.approx(0.5) and better.p_value < 0.01
    assert 0.0 not in better.interval
    noisy = paired_bootstrap(errors + rng.normal(scale=0.01, size=errors.size), errors, ids, n_resamples=500, seed=1)
    assert noisy.p_value > 0.05


def test_bad_settings_are_named():
    ids, errors, uncertainty = scenes(np.random.default_rng(9))
    with pytest.raises(MetricInputError, match="r_auc_errors needs the uncertainty"):
        scene_bootstrap(ids, r_auc_errors={"e": errors})
    with pytest.raises(MetricInputError, match="confidence must lie strictly between 0 and 1; got 95"):
        scene_bootstrap(ids, means={"e": errors}, confidence=95)
    with pytest.raises(MetricInputError, match="statistic must be 'mean' or 'r_auc'; got 'median'"):
        paired_bootstrap(errors, errors, ids, statistic="median")
    with pytest.raises(MetricInputError, match="needs uncertainty_a"):
        paired_bootstrap(errors, errors, ids, statistic="r_auc")
    with pytest.raises(MetricInputError, match=r"means\['e'\] must have length N"):
        scene_bootstrap(ids, means={"e": errors[:-1]})
