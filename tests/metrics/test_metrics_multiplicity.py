"""Statistics of multiplicity vectors against the same statistics of the explicitly duplicated requests."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from benchmark.metrics import (
    counts_layout,
    f_beta_retention,
    iter_resample_counts,
    ood_roc_auc,
    paired_bootstrap,
    r_auc,
    r_auc_weighted,
    scene_bootstrap,
    scene_codes,
    scene_resampled_scores,
    score_counts,
    sort_uncertainty,
)
from benchmark.metrics.harmonic import NTimesHarmonic
from benchmark.metrics.multiplicity import Workspace


def duplicated_f_auc(errors, uncertainty, counts, threshold=1.0, beta=1.0):
    """F-beta AUC of the duplicated requests in the official order, ``F_r = (1 + b^2) TP_r / (b^2 T + r)``."""
    retention = np.argsort(-uncertainty, kind="mergesort")[::-1]
    copies = np.repeat((errors <= threshold)[retention].astype(np.float64), counts[retention])
    tp = np.cumsum(copies)
    if copies.size == 0 or tp[-1] == 0:
        return np.nan
    f = (1 + beta**2) * tp / (beta**2 * tp[-1] + np.arange(1, copies.size + 1))
    return (f.sum() - f[-1] / 2) / (copies.size + 1)


def inputs(rng, n, n_scenes, tied):
    scenes = rng.integers(0, n_scenes, size=n)
    errors = rng.gamma(2.0, 0.6, size=n)
    uncertainty = np.round(errors + rng.normal(0, 0.5, n), 1) if tied else rng.normal(size=n)
    is_ood = rng.random(n_scenes)[scenes] < 0.4
    return scenes, errors, uncertainty, is_ood


def check_against_duplicates(scenes, errors, uncertainty, is_ood, scene_counts, f_rtol=1e-12):
    n_scenes = scene_counts.shape[1]
    layout = counts_layout(uncertainty, scenes, n_scenes, errors=[errors, errors**2], is_ood=is_ood,
                           f_errors=errors)
    scores = score_counts(layout, scene_counts)
    for b, row in enumerate(scene_counts):
        c = row[scenes]
        if c.sum() == 0:
            assert np.isnan(scores.r_auc[:, b]).all() and np.isnan(scores.roc_auc[b]) and np.isnan(scores.f_auc[b])
            continue
        e, u, ood = np.repeat(errors, c), np.repeat(uncertainty, c), np.repeat(is_ood, c)
        assert scores.r_auc[0, b] == pytest.approx(r_auc(e, u), rel=1e-12)
        assert scores.r_auc[1, b] == pytest.approx(r_auc(e**2, u), rel=1e-12)
        np.testing.assert_allclose(scores.roc_auc[b], ood_roc_auc(u, ood), rtol=1e-13)  # NaN with one class
        np.testing.assert_allclose(scores.f_auc[b], duplicated_f_auc(errors, uncertainty, c), rtol=f_rtol)
        if np.isfinite(scores.f_auc[b]):  # the devkit's form, with its 1e-10 term
            assert scores.f_auc[b] == pytest.approx(f_beta_retention(e, u).f_auc, abs=1e-8)


@pytest.mark.parametrize("tied", [False, True], ids=["distinct-U", "tied-U"])
@pytest.mark.parametrize("n", [1, 2, 7, 300, 5000])
def test_every_statistic_equals_the_duplicated_resample(n, tied):
    rng = np.random.default_rng(n + tied)
    n_scenes = max(1, n // 4)
    scenes, errors, uncertainty, is_ood = inputs(rng, n, n_scenes, tied)
    counts = rng.integers(0, 4, size=(6, n_scenes))
    counts[1] = 0  # nothing drawn
    counts[2, : n_scenes // 2] = 0  # scenes not drawn
    check_against_duplicates(scenes, errors, uncertainty, is_ood, counts)


def test_many_blocks_and_a_partial_batch():
    rng = np.random.default_rng(11)
    n, n_scenes = 40_000, 8_000
    scenes, errors, uncertainty, is_ood = inputs(rng, n, n_scenes, tied=True)
    counts = np.vstack(list(iter_resample_counts(n_scenes, 3, rng)))
    layout = counts_layout(uncertainty, scenes, n_scenes, errors=[errors], is_ood=is_ood, f_errors=errors)
    assert counts.shape[0] < layout.batch and layout.cell_entry.shape[0] > 1  # several blocks, one partial batch
    check_against_duplicates(scenes, errors, uncertainty, is_ood, counts)


def test_large_counts_take_the_64_bit_path():
    rng = np.random.default_rng(12)
    scenes, errors, uncertainty, is_ood = inputs(rng, 6, 3, tied=True)
    counts = np.array([[50_000, 3, 70_000], [1, 0, 40_000]])  # (6 x 70,000 + 1) x 70,003 > 2**31
    check_against_duplicates(scenes, errors, uncertainty, is_ood, counts, f_rtol=1e-11)


def test_constant_u_and_one_class():
    rng = np.random.default_rng(13)
    scenes, errors, _, _ = inputs(rng, 50, 10, tied=False)
    counts = rng.integers(0, 3, size=(4, 10))
    check_against_duplicates(scenes, errors, np.zeros(50), np.ones(50, bool), counts)
    check_against_duplicates(scenes, errors, np.zeros(50), rng.random(50) < 0.5, counts)


def test_a_reused_workspace_gives_the_same_numbers_and_one_vector_works_alone():
    rng = np.random.default_rng(14)
    scenes, errors, uncertainty, is_ood = inputs(rng, 2000, 300, tied=True)
    layout = counts_layout(uncertainty, scenes, 300, errors=[errors], is_ood=is_ood, f_errors=errors)
    counts = rng.integers(0, 3, size=(9, 300))
    fresh = score_counts(layout, counts)
    ws = Workspace()
    score_counts(layout, counts[:2], ws)  # a different batch size first
    reused = score_counts(layout, counts, ws)
    single = score_counts(layout, counts[4])
    for name in ("r_auc", "roc_auc", "f_auc"):
        np.testing.assert_array_equal(getattr(fresh, name), getattr(reused, name))
        np.testing.assert_allclose(getattr(fresh, name)[..., 4], getattr(single, name), rtol=1e-13)


def test_resampled_scores_are_the_bootstraps_replicates_bit_for_bit():
    rng = np.random.default_rng(15)
    scenes, errors, uncertainty, is_ood = inputs(rng, 3000, 200, tied=True)
    other_u = np.round(uncertainty * 0.7, 1)
    scores = scene_resampled_scores(scenes, uncertainty, errors=[errors], is_ood=is_ood, f_errors=errors,
                                    n_resamples=150, seed=4)
    boot = scene_bootstrap(scenes, r_auc_errors={"e": errors}, uncertainty=uncertainty, n_resamples=150, seed=4)
    np.testing.assert_array_equal(scores.r_auc[0], boot.r_auc["e"].replicates)
    other = scene_resampled_scores(scenes, other_u, errors=[errors * 2], n_resamples=150, seed=4)
    paired = paired_bootstrap(errors, errors * 2, scenes, statistic="r_auc", uncertainty_a=uncertainty,
                              uncertainty_b=other_u, n_resamples=150, seed=4)
    np.testing.assert_array_equal(paired.replicates, scores.r_auc[0] - other.r_auc[0])
    codes, n_scenes = scene_codes(scenes)
    first = next(iter_resample_counts(n_scenes, 150, np.random.default_rng(4)))[0]
    c = first[codes]
    assert scores.roc_auc[0] == pytest.approx(ood_roc_auc(np.repeat(uncertainty, c), np.repeat(is_ood, c)), rel=1e-13)
    assert scores.f_auc[0] == pytest.approx(duplicated_f_auc(errors, uncertainty, c), rel=1e-12)


def test_weighted_r_auc_from_an_order_alone():
    rng = np.random.default_rng(16)
    _, errors, uncertainty, _ = inputs(rng, 200, 50, tied=True)
    counts = rng.integers(0, 4, size=200)
    expected = r_auc(np.repeat(errors, counts), np.repeat(uncertainty, counts))
    got = r_auc_weighted(errors, None, counts, order=sort_uncertainty(uncertainty))
    assert got == pytest.approx(expected, rel=1e-12)


def test_harmonic_table_is_exact_and_does_not_depend_on_its_size():
    table = NTimesHarmonic(40)
    small = table.at_least(40).copy()
    grown = table.at_least(1000)
    assert grown.shape[0] >= 1000
    np.testing.assert_array_equal(grown[:40], small)
    harmonic = Fraction(0)
    for n in range(1, 1000):
        harmonic += Fraction(1, n)
        exact = n * harmonic
        assert abs(Fraction(grown[n].real) + Fraction(grown[n].imag) - exact) <= exact * Fraction(1, 10**18)


def test_an_fbeta_whose_square_is_not_an_integer_is_refused():
    with pytest.raises(ValueError, match=r"f_beta \*\* 2 must be an integer"):
        counts_layout(np.zeros(3), np.zeros(3, int), 1, f_errors=np.zeros(3), f_beta=0.5)
