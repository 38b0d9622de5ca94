"""Whole curves for figures: retention curves with their references, the shifted share among those retained."""

import numpy as np
import pytest
from _metrics_reference import reference_retention_curve

from benchmark.metrics import r_auc, r_auc_optimal, r_auc_random, retention_curves, shifted_share_curve


def test_constant_uncertainty_keeps_the_overall_share_whatever_the_order():
    is_ood = np.array([1, 1, 0, 0, 0, 0, 0, 1, 0, 0], bool)
    share = shifted_share_curve(np.zeros(10), is_ood)
    np.testing.assert_allclose(share[:-1], 0.3)
    assert np.isnan(share[-1])  # nothing retained has no share
    np.testing.assert_array_equal(shifted_share_curve(np.zeros(10), is_ood[::-1]), share)


def test_uncertainty_that_flags_shift_rejects_shifted_first():
    is_ood = np.array([0, 1, 0, 1, 0, 0, 0, 0, 1, 0], bool)
    share = shifted_share_curve(is_ood.astype(float) + np.linspace(0, 0.1, 10), is_ood)
    assert share[0] == pytest.approx(0.3)  # nothing rejected: the overall share
    assert share[1] == pytest.approx(2 / 9)  # the most uncertain (shifted) request rejected
    assert share[3] == 0.0 and share[9] == 0.0


def test_shifted_share_against_a_loop_over_retained_counts():
    rng = np.random.default_rng(4)
    u, is_ood = np.round(rng.random(60), 1), rng.random(60) < 0.4  # rounded: ties
    share = shifted_share_curve(u, is_ood)
    grouped = np.array([is_ood[u == value].mean() for value in u])  # each request as its tie group's share
    ordered = grouped[np.argsort(u, kind="stable")]
    for rejected in range(60):
        assert share[rejected] == pytest.approx(ordered[: 60 - rejected].mean(), rel=1e-12)


def test_retention_curves_and_their_areas():
    rng = np.random.default_rng(2)
    errors, u = rng.gamma(2.0, 1.0, 50), np.round(rng.random(50), 1)
    curves = retention_curves(errors, u)
    np.testing.assert_allclose(curves.submitted, reference_retention_curve(errors, u), rtol=1e-12)
    np.testing.assert_allclose(curves.optimal, reference_retention_curve(errors, errors), rtol=1e-12)
    np.testing.assert_allclose(curves.random, errors.mean() * np.linspace(1, 0, 51), rtol=1e-12)
    for curve, area in ((curves.submitted, r_auc(errors, u)), (curves.optimal, r_auc_optimal(errors)),
                        (curves.random, r_auc_random(errors))):
        assert curve.mean() == pytest.approx(area, rel=1e-12)
