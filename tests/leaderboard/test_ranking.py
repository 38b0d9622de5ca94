"""Ranking, significance and the tie rule on submissions of known quality."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from benchmark.errors import BenchmarkError
from benchmark.formats import save_submission
from benchmark.leaderboard import LeaderboardConfig, collect_submissions, leaderboard

from lb_constructed import make_ground_truth, noisy_submission

CONFIG = LeaderboardConfig(n_resamples=200, seed=0)


@pytest.fixture
def ranked(benchmark_files, tmp_path):
    gt_path, folder = benchmark_files({
        "c_worst.npz": (3.0, {"team": "worst"}),
        "a_best.npz": (0.1, {"team": "best"}),
        "b_middle.npz": (0.8, {"team": "middle"}),
    })
    shutil.copyfile(folder / "a_best.npz", folder / "d_best_copy.npz")
    return leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache")


def test_order_follows_noise_on_every_subset(ranked):
    for subset in ("full", "in_distribution", "shifted"):
        ids = [row.entry_id for row in ranked.tables[subset].rows]
        assert ids == ["a_best.npz", "d_best_copy.npz", "b_middle.npz", "c_worst.npz"], subset
    assert [e.entry_id for e in ranked.entries][0] == "a_best.npz"


def test_huge_gap_is_significant_and_identical_copy_is_not(ranked):
    rows = {row.entry_id: row for row in ranked.tables["full"].rows}
    assert rows["a_best.npz"].versus_leader is None
    worst = rows["c_worst.npz"].versus_leader
    assert worst.significant and worst.p_value < 0.01
    assert worst.low > 0 and worst.difference == pytest.approx(
        rows["c_worst.npz"].cells["r_auc_cnll"].value - rows["a_best.npz"].cells["r_auc_cnll"].value)
    copy = rows["d_best_copy.npz"].versus_leader
    assert copy.difference == 0.0 and not copy.significant


def test_cells_have_intervals_around_values_and_directions(ranked):
    row = ranked.tables["full"].rows[0]
    for key in ("r_auc_cnll", "cnll", "min_ade", "min_fde", "weighted_ade", "r_auc_weighted_ade", "miss_rate_2m"):
        cell = row.cells[key]
        assert cell.low <= cell.value <= cell.high, key
    assert np.isfinite(row.cells["ood_roc_auc"].value)
    assert np.isnan(ranked.tables["shifted"].rows[0].cells["ood_roc_auc"].value)  # one class only
    directions = {c["key"]: c["lower_is_better"] for c in ranked.to_json_dict()["columns"]}
    assert directions["r_auc_cnll"] and not directions["ood_roc_auc"] and not directions["f1_auc_weighted_ade"]


def test_informative_uncertainty_beats_constant_at_equal_accuracy(tmp_path):
    gt = make_ground_truth()
    from benchmark.formats import save_ground_truth

    save_ground_truth(gt, tmp_path / "gt.npz")
    save_submission(noisy_submission(gt, 0.5, seed=7, informative=False), tmp_path / "a_constant.npz")
    save_submission(noisy_submission(gt, 0.5, seed=7, informative=True), tmp_path / "b_informative.npz")
    board = leaderboard([tmp_path / "a_constant.npz", tmp_path / "b_informative.npz"],
                        ground_truth=tmp_path / "gt.npz", config=CONFIG, cache_dir=None)
    rows = board.tables["full"].rows
    assert [r.entry_id for r in rows] == ["b_informative.npz", "a_constant.npz"]
    # same predictions, so the same mean cNLL: the order comes from the uncertainty alone
    assert rows[0].cells["cnll"].value == pytest.approx(rows[1].cells["cnll"].value)


def test_tie_broken_by_entry_id_whatever_the_input_order(ranked, benchmark_files, tmp_path):
    gt_path = tmp_path / "gt.npz"
    folder = tmp_path / "submissions"
    forward = leaderboard([folder / "a_best.npz", folder / "d_best_copy.npz"], ground_truth=gt_path,
                          config=CONFIG, cache_dir=tmp_path / "cache")
    backward = leaderboard([folder / "d_best_copy.npz", folder / "a_best.npz"], ground_truth=gt_path,
                           config=CONFIG, cache_dir=tmp_path / "cache")
    assert [r.entry_id for r in forward.tables["full"].rows] == [r.entry_id for r in backward.tables["full"].rows]


def test_same_seed_same_intervals(ranked, tmp_path):
    again = leaderboard([tmp_path / "submissions"], ground_truth=tmp_path / "gt.npz", config=CONFIG, cache_dir=None)
    assert again.to_json_dict()["tables"] == ranked.to_json_dict()["tables"]


def test_collect_reports_missing_and_empty(tmp_path):
    with pytest.raises(BenchmarkError, match="does not exist"):
        collect_submissions([tmp_path / "nope.npz"])
    with pytest.raises(BenchmarkError, match=r"no submission files \(\*\.npz, \*\.pb\) found"):
        collect_submissions([tmp_path])


def _direct_paired_test(board, leader_id: str, entry_id: str, subset: str):
    """The paired scene bootstrap of R-AUC cNLL of two entries, drawn afresh from their per-request tables."""
    from benchmark.metrics import paired_bootstrap
    from benchmark.results import subset_masks

    a, b = board.entry(entry_id).result.per_request, board.entry(leader_id).result.per_request
    rows = subset_masks(a["is_ood"].to_numpy(bool))[subset]
    scenes = a.index.get_level_values("scene_id").to_numpy()[rows]
    return paired_bootstrap(a["cnll"].to_numpy()[rows], b["cnll"].to_numpy()[rows], scenes, statistic="r_auc",
                            uncertainty_a=a["uncertainty"].to_numpy()[rows],
                            uncertainty_b=b["uncertainty"].to_numpy()[rows], n_resamples=CONFIG.n_resamples,
                            seed=CONFIG.seed)


def test_paired_tests_equal_the_direct_paired_bootstrap_of_each_pair(ranked):
    for subset, table in ranked.tables.items():
        for row in table.rows[1:]:
            direct = _direct_paired_test(ranked, table.rows[0].entry_id, row.entry_id, subset)
            got = row.versus_leader
            assert (got.difference, got.low, got.high, got.p_value) == (
                direct.difference, direct.interval.low, direct.interval.high, direct.p_value), (subset, row.entry_id)


def test_cells_are_the_evaluation_figures(ranked):
    entry = ranked.entry("b_middle.npz")
    row = next(r for r in ranked.tables["shifted"].rows if r.entry_id == "b_middle.npz")
    summary = entry.result.subsets["shifted"].metrics
    assert (row.cells["cnll"].value, row.cells["cnll"].low) == (summary["cnll"].mean, summary["cnll"].ci95.low)
    assert row.cells["r_auc_cnll"].high == summary["cnll"].r_auc_ci95.high
    f1 = summary["weighted_ade"]
    assert (row.cells["f1_auc_weighted_ade"].value, row.cells["f1_auc_weighted_ade"].low) == (f1.f_auc,
                                                                                              f1.f_auc_ci95.low)


def test_scenes_out_of_sorted_order_give_the_direct_paired_tests(tmp_path):
    from dataclasses import replace

    from benchmark.formats import save_ground_truth

    gt = make_ground_truth()
    order = np.argsort(-np.arange(gt.n) // 4, kind="stable")  # scenes in reverse order
    gt = replace(gt, scene_id=gt.scene_id[order], track_id=gt.track_id[order], trajectory=gt.trajectory[order],
                 is_ood=gt.is_ood[order], tags={k: v[order] for k, v in gt.tags.items()})
    save_ground_truth(gt, tmp_path / "gt.npz")
    for i, noise in enumerate((0.2, 0.9)):
        save_submission(noisy_submission(gt, noise, seed=30 + i), tmp_path / f"s{i}.npz")
    board = leaderboard([tmp_path / "s0.npz", tmp_path / "s1.npz"], ground_truth=tmp_path / "gt.npz", config=CONFIG,
                        cache_dir=None, workers=1)
    for subset, table in board.tables.items():  # one scene coding: the evaluations' replicates are the direct ones
        direct = _direct_paired_test(board, table.rows[0].entry_id, table.rows[1].entry_id, subset)
        got = table.rows[1].versus_leader
        assert (got.difference, got.low, got.high, got.p_value) == (
            direct.difference, direct.interval.low, direct.interval.high, direct.p_value), subset


def test_ground_truth_without_shifted_requests_ranks_and_reports(tmp_path):
    import dataclasses

    from benchmark.formats import save_ground_truth
    from benchmark.report.writers import write_report

    gt = make_ground_truth()
    gt = dataclasses.replace(gt, is_ood=np.zeros(gt.n, bool))
    save_ground_truth(gt, tmp_path / "gt.npz")
    paths = []
    for i, noise in enumerate((0.2, 1.5)):
        paths.append(tmp_path / f"s{i}.npz")
        save_submission(noisy_submission(gt, noise, seed=i), paths[-1])
    board = leaderboard(paths, ground_truth=tmp_path / "gt.npz", config=CONFIG, cache_dir=None)
    assert [row.entry_id for row in board.tables["full"].rows] == ["s0.npz", "s1.npz"]
    assert board.tables["full"].rows[1].versus_leader.significant
    shifted = board.tables["shifted"]
    assert shifted.n_requests == 0
    versus = shifted.rows[1].versus_leader
    assert np.isnan(versus.p_value) and not versus.significant
    written = write_report(board, tmp_path / "report")
    assert all(p.exists() for p in written.values())
