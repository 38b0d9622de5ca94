"""evaluate(): hand-computed cases, order independence, subsets on their own, JSON, files."""

import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmark import metrics
from benchmark.errors import BenchmarkError, InvalidInputError
from benchmark.evaluate import CORE_METRICS, SUBSETS, evaluate, evaluate_files
from benchmark.formats import convert, ground_truth_from_arrays, save_ground_truth, save_submission, validate_submission
from synthetic_submissions import synthetic_arrays

FAST = {"n_resamples": 50}


def make(n=48, k=3, seed=0, **changes):
    sub, gt = synthetic_arrays(n, k, seed=seed)
    sub.update(changes)
    return validate_submission(sub).raise_if_invalid(), ground_truth_from_arrays(gt)


def test_perfect_prediction_scores_zero():
    _, gt = make()
    n = gt.n
    traj = np.zeros((n, 2, 25, 2), dtype=np.float32)
    traj[:, 0] = gt.trajectory.astype(np.float32)
    traj[:, 1] = traj[:, 0] + 50.0  # a far mode with weight 0
    truth = ground_truth_from_arrays(
        {"scene_id": gt.scene_id, "track_id": gt.track_id, "trajectory": traj[:, 0].astype(np.float64), "is_ood": gt.is_ood}
    )
    weights = np.tile(np.array([1.0, 0.0], dtype=np.float32), (n, 1))
    sub = validate_submission(
        {"scene_id": gt.scene_id, "track_id": gt.track_id, "trajectories": traj, "weights": weights,
         "uncertainty": np.arange(n, dtype=np.float32)}
    ).raise_if_invalid()
    full = evaluate(sub, truth, **FAST).subsets["full"].metrics
    for name in ("min_ade", "min_fde", "top1_ade", "top1_fde", "weighted_ade", "weighted_fde", "cnll"):
        assert full[name].mean == 0.0, name
    assert full["avg_ade"].mean == pytest.approx(50 * math.sqrt(2) / 2)


def test_constant_offset_of_one_one():
    _, gt = make(n=30)
    offset = gt.trajectory[:, None].repeat(4, axis=1) + 1.0  # every mode off by (1, 1)
    sub = validate_submission(
        {"scene_id": gt.scene_id, "track_id": gt.track_id, "trajectories": offset.astype(np.float32),
         "weights": np.full((30, 4), 0.25, dtype=np.float32), "uncertainty": np.linspace(0, 1, 30, dtype=np.float32)}
    ).raise_if_invalid()
    full = evaluate(sub, gt, **FAST).subsets["full"].metrics
    for name in CORE_METRICS[:-1]:
        assert full[name].mean == pytest.approx(math.sqrt(2), abs=1e-5), name
    # cNLL = -log sum_k w_k exp(-1/2 sum_t ||(1, 1)||^2) = 25 (float32 coordinates: about 1e-5 off)
    assert full["cnll"].mean == pytest.approx(25.0, abs=1e-3)
    assert full["min_ade"].r_auc == pytest.approx(full["min_ade"].r_auc_random, rel=1e-4)


def test_shuffled_rows_give_identical_results():
    sub, gt = make(seed=4)
    order = np.random.default_rng(1).permutation(sub.n)
    arrays = {name: getattr(sub, name)[order] for name in ("scene_id", "track_id", "trajectories", "weights", "uncertainty")}
    shuffled = validate_submission(arrays).raise_if_invalid()
    a, b = evaluate(sub, gt, **FAST), evaluate(shuffled, gt, **FAST)
    ja, jb = a.to_json_dict(), b.to_json_dict()
    ja["submission"].pop("source"), jb["submission"].pop("source")
    assert ja == jb
    pd.testing.assert_frame_equal(a.per_request, b.per_request)


def test_subsets_are_scored_on_their_own_requests():
    sub, gt = make(n=120, seed=2)
    result = evaluate(sub, gt, **FAST)
    table = result.per_request
    for name, rows in (("full", slice(None)), ("in_distribution", ~table.is_ood.to_numpy()), ("shifted", table.is_ood.to_numpy())):
        part = table[rows]
        m = result.subsets[name].metrics["cnll"]
        assert result.subsets[name].n == len(part)
        assert m.mean == pytest.approx(part.cnll.mean(), rel=1e-12)
        assert m.r_auc == pytest.approx(metrics.r_auc(part.cnll.to_numpy(), part.uncertainty.to_numpy()), rel=1e-12)
        assert m.r_auc_optimal == pytest.approx(metrics.r_auc_optimal(part.cnll.to_numpy()), rel=1e-12)
    assert 0 < result.subsets["shifted"].n < result.subsets["full"].n
    assert result.subsets["full"].ood_roc_auc == pytest.approx(metrics.ood_roc_auc(table.uncertainty.to_numpy(), table.is_ood.to_numpy()))


def test_per_request_table_is_keyed_in_ground_truth_order():
    sub, gt = make(seed=3)
    table = evaluate(sub, gt, **FAST).per_request
    assert table.index.names == ["scene_id", "track_id"]
    assert list(table.index) == list(zip(gt.scene_id.tolist(), gt.track_id.tolist()))
    assert {"is_ood", "uncertainty", *CORE_METRICS, "miss_rate_2m"} <= set(table.columns)


def test_key_mismatch_is_rejected_with_every_key():
    sub, gt = make()
    arrays = {name: getattr(sub, name) for name in ("scene_id", "trajectories", "weights", "uncertainty")}
    arrays["track_id"] = sub.track_id + np.where(np.arange(sub.n) < 2, 1000, 0)
    other = validate_submission(arrays).raise_if_invalid()
    with pytest.raises(InvalidInputError) as caught:
        evaluate(other, gt, **FAST)
    assert caught.value.counts() == {"unknown_key": 2, "missing_key": 2}


def test_json_has_the_documented_keys_and_nulls():
    sub, gt = make()
    truth = ground_truth_from_arrays(
        {"scene_id": gt.scene_id, "track_id": gt.track_id, "trajectory": gt.trajectory, "is_ood": np.zeros(gt.n, dtype=bool)}
    )
    doc = evaluate(sub, truth, **FAST).to_json_dict()
    json.dumps(doc, allow_nan=False)
    for key in ("schema_version", "package_version", "git_commit", "config", "seed", "subsets"):
        assert key in doc
    assert set(doc["subsets"]) == set(SUBSETS)
    for subset in SUBSETS:
        for name in CORE_METRICS:
            assert {"mean", "r_auc", "r_auc_random", "r_auc_optimal", "ci95"} <= set(doc["subsets"][subset]["metrics"][name])
    shifted = doc["subsets"]["shifted"]
    assert shifted["n"] == 0 and all(v is None for v in shifted["metrics"]["cnll"].values() if v is not True)
    assert doc["subsets"]["full"]["ood_roc_auc"] is None  # one class only
    assert doc["config"]["n_resamples"] == 50 and doc["seed"] == 0


def test_f_beta_with_nothing_acceptable_is_null():
    sub, gt = make()
    far = validate_submission(
        {"scene_id": sub.scene_id, "track_id": sub.track_id, "trajectories": sub.trajectories + np.float32(100),
         "weights": sub.weights, "uncertainty": sub.uncertainty}
    ).raise_if_invalid()
    m = evaluate(far, gt, **FAST).subsets["full"].metrics["min_ade"]
    assert m.f_auc is None and m.f95 is None
    near = evaluate(sub, gt, **FAST).subsets["full"].metrics["min_ade"]
    assert near.f_auc is not None and 0 <= near.f_auc <= 1


class TestIntervals:
    def test_intervals_bracket_the_value_and_depend_on_the_seed(self):
        sub, gt = make(n=240, seed=5)
        a = evaluate(sub, gt, n_resamples=200, seed=1).subsets["full"].metrics["cnll"]
        b = evaluate(sub, gt, n_resamples=200, seed=1).subsets["full"].metrics["cnll"]
        c = evaluate(sub, gt, n_resamples=200, seed=2).subsets["full"].metrics["cnll"]
        assert a.ci95.low < a.mean < a.ci95.high
        assert a.r_auc_ci95.low < a.r_auc < a.r_auc_ci95.high
        assert a.ci95 == b.ci95 and a.ci95 != c.ci95

    def test_no_resamples_no_intervals(self):
        sub, gt = make()
        m = evaluate(sub, gt, n_resamples=0).subsets["full"].metrics["cnll"]
        assert m.ci95 is None and m.r_auc_ci95 is None and m.mean is not None


def _explicit_resamples(groups, n_resamples, seed):
    """Index arrays of each scene resample: every request of a drawn scene, once per draw, in input order."""
    codes, n_scenes = metrics.scene_codes(groups)
    for counts in metrics.iter_resample_counts(n_scenes, n_resamples, np.random.default_rng(seed)):
        for row in counts:
            yield np.repeat(np.arange(len(codes)), row[codes])


def test_f_beta_and_ood_intervals_against_the_resamples_built_out():
    sub, gt = make(n=400, seed=3)
    plain = evaluate(sub, gt, **FAST).to_json_dict()
    assert "f_auc_ci95" not in plain["subsets"]["full"]["metrics"]["min_ade"]
    assert "ood_roc_auc_ci95" not in plain["subsets"]["full"]
    result = evaluate(sub, gt, f_auc_intervals=("min_ade",), ood_interval=True, f_threshold=2.0, **FAST)
    doc = result.to_json_dict()
    table = result.per_request
    scenes = table.index.get_level_values("scene_id").to_numpy()
    errors, u, is_ood = table["min_ade"].to_numpy(), table["uncertainty"].to_numpy(), table["is_ood"].to_numpy()
    resamples = list(_explicit_resamples(scenes, FAST["n_resamples"], 0))
    f1 = np.quantile([metrics.f_beta_retention(errors[i], u[i], threshold=2.0).f_auc for i in resamples],
                     [0.025, 0.975])
    ood = np.quantile([metrics.ood_roc_auc(u[i], is_ood[i]) for i in resamples], [0.025, 0.975])
    got = doc["subsets"]["full"]["metrics"]["min_ade"]["f_auc_ci95"]
    assert (got["low"], got["high"]) == pytest.approx(tuple(f1), abs=1e-8)
    got = doc["subsets"]["full"]["ood_roc_auc_ci95"]
    assert (got["low"], got["high"]) == pytest.approx(tuple(ood), abs=1e-12)
    assert doc["subsets"]["shifted"]["ood_roc_auc_ci95"] is None
    assert doc["subsets"]["full"]["metrics"]["cnll"]["mean"] == plain["subsets"]["full"]["metrics"]["cnll"]["mean"]
    with pytest.raises(BenchmarkError, match="f_auc_intervals names 'cnll', which is not in f_metrics"):
        evaluate(sub, gt, f_auc_intervals=("cnll",), **FAST)


def _numbers(doc, path=""):
    """Every number of a JSON document by its path."""
    if isinstance(doc, dict):
        return {k: v for key, value in doc.items() for k, v in _numbers(value, f"{path}.{key}").items()}
    return {path: doc} if isinstance(doc, float) else {}


def test_intervals_do_not_depend_on_the_order_of_the_ground_truth_rows():
    sub, gt = make(n=400, seed=6)  # scene_0 .. scene_33: rows not in sorted order of the scene ids
    order = np.random.default_rng(2).permutation(gt.n)
    shuffled = ground_truth_from_arrays({"scene_id": gt.scene_id[order], "track_id": gt.track_id[order],
                                         "trajectory": gt.trajectory[order], "is_ood": gt.is_ood[order]})
    options = {"f_auc_intervals": ("min_ade",), "ood_interval": True, **FAST}
    a, b = evaluate(sub, gt, **options).to_json_dict(), evaluate(sub, shuffled, **options).to_json_dict()
    numbers_a, numbers_b = _numbers(a["subsets"]), _numbers(b["subsets"])
    assert any("ci95.low" in key for key in numbers_a) and numbers_a.keys() == numbers_b.keys()
    assert numbers_b == pytest.approx(numbers_a, rel=1e-9)  # the same resamples: equal up to summation order


@pytest.mark.parametrize("options", [{"n_resamples": 0}, {"f_auc_intervals": ("min_ade",), "ood_interval": True, **FAST}],
                         ids=["no intervals", "every interval"])
def test_json_document_reads_back_into_the_same_result(options):
    from benchmark.evaluate import EvaluationResult

    sub, gt = make(n=60, seed=7)
    tags = {"tag_track": np.where(gt.is_ood, "AnnArbor", "Moscow"), "tag_kMoveLeft": np.arange(gt.n) % 3 == 0}
    truth = ground_truth_from_arrays({"scene_id": gt.scene_id, "track_id": gt.track_id, "trajectory": gt.trajectory,
                                      "is_ood": gt.is_ood, **tags})
    result = evaluate(sub, truth, **options)
    back = EvaluationResult.from_json_dict(json.loads(json.dumps(result.to_json_dict())), result.per_request)
    assert back.to_json_dict() == result.to_json_dict()
    assert back.subsets == result.subsets and back.config == result.config
    assert back.metric_names == result.metric_names and back.breakdown is not None


def test_tag_breakdown():
    sub, gt = make(n=60)
    tags = {"tag_track": np.where(np.arange(60) < 20, "Moscow", "AnnArbor"), "tag_kMoveLeft": np.arange(60) % 2 == 0}
    truth = ground_truth_from_arrays(
        {"scene_id": gt.scene_id, "track_id": gt.track_id, "trajectory": gt.trajectory, "is_ood": gt.is_ood, **tags}
    )
    result = evaluate(sub, truth, **FAST)
    table = result.per_request
    row = result.breakdown.loc[("track", "Moscow")]
    assert row["n"] == 20 and row["min_ade_mean"] == pytest.approx(table.min_ade[:20].mean())
    assert result.breakdown.loc[("kMoveLeft", True), "n"] == 30
    assert result.to_json_dict()["breakdown"]["track"]["AnnArbor"]["n"] == 40


def test_files_made_by_convert_and_by_hand_score_the_same(tmp_path):
    sub_arrays, gt_arrays = synthetic_arrays(80, 3, seed=6)
    np.savez(tmp_path / "sub.npz", **sub_arrays)
    np.savez(tmp_path / "gt.npz", **gt_arrays)
    convert(tmp_path / "sub.npz", tmp_path / "sub.pb")
    convert(tmp_path / "gt.npz", tmp_path / "gt.pb")
    by_hand = evaluate_files(tmp_path / "sub.npz", tmp_path / "gt.npz", **FAST).to_json_dict()
    converted = evaluate_files(tmp_path / "sub.pb", tmp_path / "gt.pb", **FAST).to_json_dict()
    assert by_hand["subsets"] == converted["subsets"]


def test_normalisation_is_recorded(tmp_path):
    sub_arrays, gt_arrays = synthetic_arrays(40, 3, seed=7)
    sub_arrays["weights"] = sub_arrays["weights"] * np.float32(4)
    np.savez(tmp_path / "sub.npz", **sub_arrays)
    np.savez(tmp_path / "gt.npz", **gt_arrays)
    with pytest.raises(InvalidInputError, match="weight_sum"):
        evaluate_files(tmp_path / "sub.npz", tmp_path / "gt.npz", **FAST)
    result = evaluate_files(tmp_path / "sub.npz", tmp_path / "gt.npz", normalize_weights="sum", **FAST)
    assert result.to_json_dict()["config"]["normalize_weights"] == "sum"


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_per_request_file(tmp_path, suffix):
    sub, gt = make(seed=8)
    result = evaluate(sub, gt, **FAST)
    result.save_per_request(tmp_path / f"per{suffix}")
    back = pd.read_parquet(tmp_path / f"per{suffix}") if suffix == ".parquet" else pd.read_csv(tmp_path / f"per{suffix}")
    assert list(back.columns[:2]) == ["scene_id", "track_id"]
    assert back.cnll.to_numpy() == pytest.approx(result.per_request.cnll.to_numpy(), rel=1e-12)


def test_evaluate_from_python_without_torch():
    import subprocess
    import sys

    code = (
        "import sys, benchmark\n"
        "from benchmark.evaluate import evaluate\n"
        "from benchmark.formats import validate_submission, ground_truth_from_arrays\n"
        "from synthetic_submissions import synthetic_arrays\n"
        "s, g = synthetic_arrays(24, 2)\n"
        "r = evaluate(validate_submission(s).raise_if_invalid(), ground_truth_from_arrays(g), n_resamples=5)\n"
        "print(r.subsets['full'].n, benchmark.evaluate.evaluate is evaluate, 'torch' in sys.modules)\n"
    )
    tests = str(Path(__file__).parent)  # where synthetic_submissions lives
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([tests, os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.split() == ["24", "True", "False"]


def test_workers_do_not_change_the_result():
    sub, gt = make(n=96, seed=9)
    one, two = evaluate(sub, gt, n_resamples=30, workers=1), evaluate(sub, gt, n_resamples=30, workers=2)
    a, b = one.to_json_dict(), two.to_json_dict()
    assert a["config"].pop("workers") == 1 and b["config"].pop("workers") == 2
    assert a == b


def test_parquet_without_pyarrow_is_a_clear_error(monkeypatch, tmp_path):
    import importlib.util

    from benchmark.errors import BenchmarkError
    from benchmark.evaluate import check_output_path

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyarrow" else real(name, *a))
    with pytest.raises(BenchmarkError, match=r"per.parquet needs pyarrow .*; or use .csv"):
        check_output_path(tmp_path / "per.parquet", (".parquet", ".csv"))
    assert check_output_path(tmp_path / "per.csv", (".parquet", ".csv")) == ".csv"
