import numpy as np
import pytest
from _metrics_reference import reference_r_auc, reference_retention_curve

from benchmark.metrics import (
    MetricInputError,
    prediction_rejection_ratio,
    r_auc,
    r_auc_many,
    r_auc_optimal,
    r_auc_random,
    r_auc_weighted,
    retention_curve,
    sort_uncertainty,
)


def tied_inputs(rng, n):
    """Errors and U drawn from small sets, so both have many exact ties."""
    errors = rng.choice([0.0, 0.5, 1.0, 1.5, 4.0], size=n)
    uncertainty = rng.integers(0, max(2, n // 4), size=n).astype(np.float64) / 3.0
    return errors, uncertainty


# ---------------------------------------------------------------- hand-computed cases


def test_two_requests_more_certain_has_the_smaller_error():
    # ascending U keeps request 1 (error 1) first: points (3/2, 1/2, 0)
    np.testing.assert_allclose(retention_curve([2.0, 1.0], [1.0, 0.0]), [1.5, 0.5, 0.0])
    assert r_auc([2.0, 1.0], [1.0, 0.0]) == pytest.approx(2 / 3, rel=1e-15)


def test_ties_in_u_average_the_errors_of_the_tie_group():
    # U groups {0, 1} -> 0.5, {3, 4} -> 3.5, {2} -> 2; sorted 0.5 0.5 3.5 3.5 2
    curve = retention_curve(np.arange(5.0), [0, 0, 2, 1, 1])
    np.testing.assert_allclose(curve, [2.0, 1.6, 0.9, 0.2, 0.1, 0.0], rtol=1e-15)
    assert r_auc(np.arange(5.0), [0, 0, 2, 1, 1]) == pytest.approx(0.8, rel=1e-15)


def test_a_constant_u_scores_exactly_the_random_baseline():
    errors = np.random.default_rng(0).random(10)
    assert r_auc(errors, np.zeros(10)) == pytest.approx(errors.mean() / 2, rel=1e-14)
    assert r_auc_random(errors) == pytest.approx(errors.mean() / 2, rel=1e-15)
    assert prediction_rejection_ratio(errors, np.zeros(10)) == pytest.approx(0.0, abs=1e-10)


def test_the_ideal_u_scores_optimal_and_prr_100():
    errors = np.random.default_rng(1).random(30)
    assert r_auc(errors, errors) == r_auc_optimal(errors)
    assert prediction_rejection_ratio(errors, errors) == pytest.approx(100.0, rel=1e-12)
    assert prediction_rejection_ratio(errors, -errors) < -90  # backwards U


def test_prr_is_undefined_when_all_errors_are_equal():
    assert np.isnan(prediction_rejection_ratio(np.ones(4), np.arange(4.0)))


def test_empty_input_is_undefined_not_zero():
    assert np.isnan(r_auc([], []))
    assert np.isnan(retention_curve([], [])).all()


def test_non_finite_or_mismatched_input_is_rejected():
    with pytest.raises(MetricInputError, match=r"uncertainty must be finite; got 1 NaN/inf value\(s\) at index 1"):
        r_auc([1.0, 2.0], [0.0, np.nan])
    with pytest.raises(MetricInputError, match="same length N; got 3 and 2"):
        r_auc([1.0, 2.0, 3.0], [0.0, 1.0])
    with pytest.raises(MetricInputError, match="counts must be non-negative"):
        r_auc_weighted([1.0, 2.0], [0.0, 1.0], [1, -1])
    with pytest.raises(MetricInputError, match="integer multiplicities"):
        r_auc_weighted([1.0, 2.0], [0.0, 1.0], [1.0, 0.5])


# ---------------------------------------------------------------- against the slow reference


@pytest.mark.parametrize("seed", range(4))
def test_curve_and_r_auc_match_the_reference_with_ties(seed):
    rng = np.random.default_rng(seed)
    errors, uncertainty = tied_inputs(rng, int(rng.integers(1, 80)))
    np.testing.assert_allclose(retention_curve(errors, uncertainty), reference_retention_curve(errors, uncertainty),
                               rtol=1e-12, atol=1e-15)
    assert r_auc(errors, uncertainty) == pytest.approx(reference_r_auc(errors, uncertainty), rel=1e-12)


# ---------------------------------------------------------------- properties


def test_curve_starts_at_the_mean_ends_at_zero_and_r_auc_is_its_mean():
    errors, uncertainty = tied_inputs(np.random.default_rng(5), 200)
    curve = retention_curve(errors, uncertainty)
    assert curve.shape == (201,)
    assert curve[0] == pytest.approx(errors.mean(), rel=1e-14)
    assert curve[-1] == 0.0
    assert r_auc(errors, uncertainty) == pytest.approx(curve.mean(), rel=1e-13)


def test_request_order_does_not_matter_even_with_ties():
    rng = np.random.default_rng(6)
    errors, uncertainty = tied_inputs(rng, 150)
    perm = rng.permutation(150)
    np.testing.assert_allclose(retention_curve(errors[perm], uncertainty[perm]), retention_curve(errors, uncertainty),
                               rtol=1e-13)
    assert r_auc(errors[perm], uncertainty[perm]) == pytest.approx(r_auc(errors, uncertainty), rel=1e-13)


def test_a_sensible_u_lies_between_optimal_and_random():
    rng = np.random.default_rng(7)
    errors = rng.gamma(2.0, size=500)
    uncertainty = errors + rng.normal(scale=1.0, size=500)
    value = r_auc(errors, uncertainty)
    assert r_auc_optimal(errors) < value < r_auc_random(errors)
    assert 0 < prediction_rejection_ratio(errors, uncertainty) < 100


def test_r_auc_many_equals_r_auc_for_each_array():
    rng = np.random.default_rng(8)
    errors, uncertainty = tied_inputs(rng, 120)
    arrays = {"a": errors, "b": rng.random(120), "c": errors**2}
    got = r_auc_many(arrays, uncertainty)
    assert list(got) == ["a", "b", "c"]
    for name, e in arrays.items():
        assert got[name] == r_auc(e, uncertainty)
    stacked = r_auc_many(np.vstack(list(arrays.values())), order=sort_uncertainty(uncertainty))
    np.testing.assert_allclose(stacked, list(got.values()), rtol=1e-15)


@pytest.mark.parametrize("ties", [False, True], ids=["distinct-U", "tied-U"])
@pytest.mark.parametrize("n", [1, 2, 9, 300, 9000])
def test_weighted_r_auc_equals_r_auc_of_the_duplicated_arrays(n, ties):
    rng = np.random.default_rng(n)
    errors, uncertainty = tied_inputs(rng, n) if ties else (rng.random(n), rng.random(n))
    counts = rng.integers(0, 4, size=n)
    counts[0] = max(counts[0], 1)
    expected = r_auc(np.repeat(errors, counts), np.repeat(uncertainty, counts))
    assert r_auc_weighted(errors, uncertainty, counts) == pytest.approx(expected, rel=1e-12)


def test_weighted_r_auc_with_unit_counts_is_r_auc_and_all_zero_counts_are_undefined():
    errors, uncertainty = tied_inputs(np.random.default_rng(9), 40)
    assert r_auc_weighted(errors, uncertainty, np.ones(40, dtype=int)) == pytest.approx(r_auc(errors, uncertainty),
                                                                                        rel=1e-13)
    assert np.isnan(r_auc_weighted(errors, uncertainty, np.zeros(40, dtype=int)))


def test_sort_uncertainty_groups_exactly_equal_values_only():
    order = sort_uncertainty(np.array([0.3, -0.0, 0.0, 0.3 + 1e-17, 0.30000000000000004]))
    assert order.n == 5 and order.has_ties
    # -0.0 == 0.0 tie; 0.3 + 1e-17 rounds to 0.3; 0.30000000000000004 is the next double
    np.testing.assert_array_equal(order.group_sizes, [2, 2, 1])
    np.testing.assert_array_equal(order.average_ranks(), [3.5, 1.5, 1.5, 3.5, 5.0])
