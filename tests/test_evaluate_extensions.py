"""evaluate()'s subset-level extensions: Waymo mAP, mode ECE, Spearman of U, OOD PR-AUC; each subset on its own."""

import json
import math

import numpy as np
import pytest
from scipy.stats import spearmanr

from benchmark import metrics
from benchmark.evaluate import SUBSETS, evaluate
from benchmark.formats import ground_truth_from_arrays, validate_submission
from synthetic_submissions import synthetic_arrays
from benchmark.subset_figures import set_metric_names

FAST = {"n_resamples": 20}
NEW_PER_REQUEST = ("waymo_miss_rate_3s", "waymo_miss_rate_5s", "energy_score", "mode_brier")


def make(n=300, k=4, seed=0, **changes):
    sub, gt = synthetic_arrays(n, k, seed=seed)
    sub.update(changes)
    return validate_submission(sub).raise_if_invalid(), ground_truth_from_arrays(gt)


def test_every_subset_has_the_new_figures_in_the_json():
    sub, gt = make()
    doc = json.loads(json.dumps(evaluate(sub, gt, **FAST).to_json_dict(), allow_nan=False))
    for subset in SUBSETS:
        block = doc["subsets"][subset]
        for name in NEW_PER_REQUEST:
            assert {"mean", "r_auc", "prr", "ci95", "lower_is_better"} <= set(block["metrics"][name])
            assert block["metrics"][name]["ci95"]["low"] <= block["metrics"][name]["mean"]
        expected = {m for m in set_metric_names((3, 5)) if m != "ood_pr_auc" or subset == "full"}
        assert set(block["set_metrics"]) == expected
        assert block["set_metrics"]["waymo_soft_map_5s"]["value"] >= block["set_metrics"]["waymo_map_5s"]["value"]
        assert sum(b["n"] for b in block["set_metrics"]["mode_ece"]["bins"]) == block["n"] * 4
    assert doc["subsets"]["full"]["set_metrics"]["ood_pr_auc"]["chance"] == pytest.approx(np.mean(gt.is_ood))


def test_subset_figures_are_those_of_the_subsets_requests_alone():
    sub, gt = make(n=400, seed=1)
    result = evaluate(sub, gt, **FAST)
    table = result.per_request
    rows_of = {key: i for i, key in enumerate(zip(sub.scene_id.tolist(), sub.track_id.tolist()))}
    sub_row = np.array([rows_of[key] for key in table.index])  # the submission row of each table row
    traj, weights, truth = sub.trajectories[sub_row], sub.weights[sub_row], gt.trajectory
    for name, rows in (("full", np.ones(gt.n, bool)), ("in_distribution", ~gt.is_ood), ("shifted", gt.is_ood)):
        figures = result.subsets[name].set_metrics
        part = table[rows]
        u = part.uncertainty.to_numpy()
        for m in ("cnll", "min_ade"):
            assert figures[f"spearman_u_{m}"].value == pytest.approx(spearmanr(u, part[m]).statistic, abs=1e-12)
        w = weights[rows].astype(np.float64)
        for h in metrics.WAYMO.horizons:
            samples = metrics.map_samples(metrics.rank_modes(w), metrics.mode_matches(traj[rows], truth[rows], h), w,
                                          metrics.trajectory_types(truth[rows]))
            for kind, soft in (("map", False), ("soft_map", True)):
                want = metrics.mean_average_precision(samples, soft=soft)
                assert figures[f"waymo_{kind}_{h.horizon_s}s"].value == pytest.approx(want.value, abs=1e-14)
        hit = part.hit_mode.to_numpy()
        is_hit = np.arange(w.shape[1])[None] == hit[:, None]
        assert figures["mode_ece"].value == pytest.approx(metrics.reliability(w.ravel(), is_hit.ravel()).ece, abs=1e-14)
    full = result.subsets["full"].set_metrics["ood_pr_auc"].value
    assert full == pytest.approx(metrics.ood_pr_auc(table.uncertainty.to_numpy(), table.is_ood.to_numpy()), abs=1e-14)


def test_per_request_table_has_the_hit_mode_and_the_trajectory_type():
    sub, gt = make(n=50, seed=2)
    table = evaluate(sub, gt, n_resamples=0).per_request
    assert {*NEW_PER_REQUEST, "hit_mode", "waymo_trajectory_type"} <= set(table.columns)
    assert set(table.waymo_trajectory_type) <= set(metrics.TRAJECTORY_TYPES)
    assert table.hit_mode.between(0, 3).all() and (table.energy_score >= -1e-12).all()


def test_one_class_leaves_the_ood_pr_auc_undefined_and_an_empty_subset_has_every_figure_undefined():
    sub, gt = make(n=40, seed=3)
    truth = ground_truth_from_arrays({"scene_id": gt.scene_id, "track_id": gt.track_id, "trajectory": gt.trajectory,
                                      "is_ood": np.zeros(gt.n, dtype=bool)})
    result = evaluate(sub, truth, n_resamples=0)
    assert result.subsets["full"].set_metrics["ood_pr_auc"].value is None
    shifted = result.subsets["shifted"].set_metrics
    assert shifted and all(m.value is None for m in shifted.values()) and "ood_pr_auc" not in shifted
    assert not math.isnan(result.subsets["full"].set_metrics["waymo_map_3s"].value)


def test_padded_modes_take_no_part_in_the_figures():
    sub, gt = make(n=120, seed=4)
    traj = np.concatenate([sub.trajectories, sub.trajectories[:, :1] + np.float32(40)], axis=1)
    weights = np.concatenate([sub.weights, np.zeros((sub.n, 1), np.float32)], axis=1)
    mask = np.ones(weights.shape, dtype=bool)
    mask[:, -1] = False
    padded = validate_submission({"scene_id": sub.scene_id, "track_id": sub.track_id, "trajectories": traj,
                                  "weights": weights, "uncertainty": sub.uncertainty, "mode_mask": mask}
                                 ).raise_if_invalid()
    a = evaluate(sub, gt, n_resamples=0).to_json_dict()["subsets"]
    b = evaluate(padded, gt, n_resamples=0).to_json_dict()["subsets"]
    assert a == b
