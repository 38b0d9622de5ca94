import warnings

import numpy as np
import pytest
from _metrics_reference import reference_f_beta, reference_roc_auc

from benchmark.metrics import MetricInputError, f_beta_retention, ood_roc_auc


def tied_inputs(rng, n):
    errors = rng.choice([0.2, 0.9, 1.0, 1.7, 3.0], size=n)
    uncertainty = rng.integers(0, max(2, n // 3), size=n).astype(np.float64)
    return errors, uncertainty


# ---------------------------------------------------------------- F-beta


def test_four_requests_by_hand():
    # ascending U retains acceptable, not, acceptable, not; 2 acceptable in all
    result = f_beta_retention([0.5, 2.0, 0.5, 2.0], [0.1, 0.2, 0.3, 0.4])
    f = [0.0, 2 * 1 * 0.5 / (1 + 0.5 + 1e-10), 2 * 0.25 / (0.5 + 0.5 + 1e-10), 2 * (2 / 3) / (2 / 3 + 1 + 1e-10),
         2 * 0.5 / (0.5 + 1 + 1e-10)]
    np.testing.assert_allclose(result.curve, f, rtol=1e-15)
    np.testing.assert_allclose(result.retention, [0, 0.2, 0.4, 0.6, 0.8])  # never reaches 1
    area = sum(0.2 * (f[r] + f[r + 1]) / 2 for r in range(4))
    assert result.f_auc == pytest.approx(area, rel=1e-14)
    assert result.f95 == result.curve[4]  # int(0.95 * 5) = 4 requests retained


def test_official_order_retains_the_later_of_two_equal_u_first():
    # the later request (index 1) is unacceptable and is retained first: F_1 = 0
    official = f_beta_retention([0.5, 2.0], [1.0, 1.0])
    assert official.curve[1] == 0.0
    swapped = f_beta_retention([2.0, 0.5], [1.0, 1.0])
    assert swapped.curve[1] > 0.6
    grouped = f_beta_retention([0.5, 2.0], [1.0, 1.0], group_ties=True)
    assert grouped.curve[1] == pytest.approx(2 * 0.5 * 0.5 / (0.5 + 0.5 + 1e-10))
    assert grouped.group_ties and not official.group_ties


def test_nothing_acceptable_gives_undefined_scores_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = f_beta_retention([2.0, 3.0, 5.0], [0.1, 0.2, 0.3])
    assert np.isnan(result.f_auc) and np.isnan(result.f95)
    assert result.curve[0] == 0.0 and np.isnan(result.curve[1:]).all()


def test_threshold_and_beta_are_used():
    errors = np.array([0.5, 1.5, 2.5, 0.1])
    u = np.array([0.4, 0.1, 0.2, 0.3])
    assert f_beta_retention(errors, u, threshold=2.0).f_auc != f_beta_retention(errors, u).f_auc
    assert f_beta_retention(errors, u, beta=2.0).f_auc != f_beta_retention(errors, u).f_auc


@pytest.mark.parametrize("group_ties", [False, True], ids=["official", "grouped"])
@pytest.mark.parametrize("seed", range(5))
def test_matches_the_explicit_loop_reference_with_ties(seed, group_ties):
    rng = np.random.default_rng(seed)
    errors, uncertainty = tied_inputs(rng, int(rng.integers(1, 70)))
    beta = [1.0, 0.5, 2.0][seed % 3]
    got = f_beta_retention(errors, uncertainty, threshold=1.0, beta=beta, group_ties=group_ties)
    area, f95, curve = reference_f_beta(errors, uncertainty, 1.0, beta, group_ties)
    np.testing.assert_allclose(got.curve, curve, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose([got.f_auc, got.f95], [area, f95], rtol=1e-12)


def test_grouped_ties_do_not_depend_on_request_order():
    rng = np.random.default_rng(11)
    errors, uncertainty = tied_inputs(rng, 60)
    perm = rng.permutation(60)
    a = f_beta_retention(errors, uncertainty, group_ties=True)
    b = f_beta_retention(errors[perm], uncertainty[perm], group_ties=True)
    np.testing.assert_allclose(a.curve, b.curve, rtol=1e-13)


def test_result_arrays_are_read_only():
    result = f_beta_retention([0.5, 2.0], [0.0, 1.0])
    with pytest.raises(ValueError):
        result.curve[0] = 1.0


# ---------------------------------------------------------------- OOD ROC-AUC


def test_roc_auc_by_hand():
    assert ood_roc_auc([0.1, 0.4, 0.35, 0.8], [False, False, True, True]) == 0.75
    assert ood_roc_auc([1.0, 1.0], [False, True]) == 0.5  # a tie earns half credit
    assert ood_roc_auc([0.0, 1.0], [0, 1]) == 1.0


def test_roc_auc_is_undefined_with_one_class():
    assert np.isnan(ood_roc_auc([0.1, 0.2], [True, True]))
    assert np.isnan(ood_roc_auc([0.1, 0.2], [False, False]))


@pytest.mark.parametrize("seed", range(3))
def test_roc_auc_matches_the_pairwise_reference(seed):
    rng = np.random.default_rng(seed)
    uncertainty = rng.integers(0, 6, size=90).astype(float)
    is_ood = rng.random(90) < 0.4
    assert ood_roc_auc(uncertainty, is_ood) == pytest.approx(reference_roc_auc(uncertainty, is_ood), rel=1e-14)


def test_roc_auc_rejects_labels_that_are_not_boolean():
    with pytest.raises(MetricInputError, match="is_ood must be boolean"):
        ood_roc_auc([0.1, 0.2], [0.5, 1.0])
