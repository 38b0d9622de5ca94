"""F1-AUC and OOD ROC-AUC intervals against a slow reference: the resamples built out explicitly."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.metrics import f_beta_retention, iter_resample_counts, ood_roc_auc, scene_codes
from benchmark.leaderboard.intervals import f_auc_interval, ood_roc_auc_interval


def explicit_resamples(groups, n_resamples, seed):
    """Index arrays of each resample: every request of a drawn scene, once per draw, in input order."""
    codes, n_scenes = scene_codes(groups)
    for counts in iter_resample_counts(n_scenes, n_resamples, np.random.default_rng(seed)):
        for row in counts:
            yield np.repeat(np.arange(len(codes)), row[codes])


@pytest.fixture
def data():
    rng = np.random.default_rng(5)
    n = 240
    groups = np.repeat(np.arange(60), 4).astype(str)
    errors = rng.gamma(2.0, 0.6, n)
    uncertainty = np.round(errors + rng.normal(0, 0.5, n), 1)  # rounded: many ties
    is_ood = np.repeat(rng.random(60) < 0.4, 4)
    return errors, uncertainty, groups, is_ood


def test_f_auc_interval_matches_explicit_resamples(data):
    errors, uncertainty, groups, _ = data
    reference = [f_beta_retention(errors[i], uncertainty[i]).f_auc for i in explicit_resamples(groups, 300, 3)]
    low, high = np.quantile(reference, [0.025, 0.975])
    interval = f_auc_interval(errors, uncertainty, groups, n_resamples=300, seed=3)
    assert interval.low == pytest.approx(low, abs=1e-8) and interval.high == pytest.approx(high, abs=1e-8)
    assert interval.low < f_beta_retention(errors, uncertainty).f_auc < interval.high


def test_ood_roc_auc_interval_matches_explicit_resamples(data):
    _, uncertainty, groups, is_ood = data
    reference = [ood_roc_auc(uncertainty[i], is_ood[i]) for i in explicit_resamples(groups, 300, 4)]
    low, high = np.quantile(reference, [0.025, 0.975])
    interval = ood_roc_auc_interval(uncertainty, is_ood, groups, n_resamples=300, seed=4)
    assert interval.low == pytest.approx(low, abs=1e-12) and interval.high == pytest.approx(high, abs=1e-12)


def test_nothing_acceptable_gives_an_undefined_interval(data):
    errors, uncertainty, groups, _ = data
    interval = f_auc_interval(errors + 100.0, uncertainty, groups, n_resamples=20)
    assert np.isnan(interval.low) and np.isnan(interval.high)


@pytest.mark.parametrize("beta", [2.0, 0.5], ids=["integer-beta-squared", "other-beta"])
def test_f_beta_auc_interval_of_another_beta_matches_explicit_resamples(data, beta):
    errors, uncertainty, groups, _ = data
    reference = [f_beta_retention(errors[i], uncertainty[i], beta=beta).f_auc
                 for i in explicit_resamples(groups, 100, 6)]
    low, high = np.quantile(reference, [0.025, 0.975])
    interval = f_auc_interval(errors, uncertainty, groups, beta=beta, n_resamples=100, seed=6)
    assert interval.low == pytest.approx(low, abs=1e-8) and interval.high == pytest.approx(high, abs=1e-8)
