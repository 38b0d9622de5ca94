"""``bench validate``, ``bench convert`` and ``bench evaluate``: exit codes, messages, files written."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from benchmark.cli import main
from synthetic_submissions import synthetic_arrays


def bench(capsys, monkeypatch, *args):
    """Run the ``bench`` entry point in-process; returns (exit code, stdout, stderr)."""
    monkeypatch.setattr(sys, "argv", ["bench", *map(str, args)])
    with pytest.raises(SystemExit) as caught:
        main()
    out = capsys.readouterr()
    return caught.value.code, out.out, out.err


@pytest.fixture
def files(tmp_path):
    sub, gt = synthetic_arrays(60, 4, seed=11)
    sub["metadata"] = np.array(json.dumps({"team": "cli"}))
    np.savez(tmp_path / "sub.npz", **sub)
    np.savez(tmp_path / "gt.npz", **gt)
    return tmp_path, sub, gt


def _write_bad(tmp_path, sub, **changes):
    arrays = {k: v.copy() for k, v in sub.items()}
    for name, change in changes.items():
        change(arrays[name])
    np.savez(tmp_path / "bad.npz", **arrays)
    return tmp_path / "bad.npz"


class TestValidate:
    def test_ok(self, capsys, monkeypatch, files):
        d, _, _ = files
        code, out, err = bench(capsys, monkeypatch, "validate", d / "sub.npz", "--ground-truth", d / "gt.npz")
        assert (code, out.strip(), err) == (0, "ok: 60 requests, 4 modes", "")

    @pytest.mark.parametrize(
        "changes, match",
        [
            ({"weights": lambda w: w.__setitem__(3, w[3] * 2)}, r"weight_sum: weights must sum to 1 .* got 2\.0"),
            ({"trajectories": lambda t: t.__setitem__((0, 0, 0, 0), np.nan)}, r"nonfinite: trajectories must be finite"),
            ({"weights": lambda w: w.__setitem__((1, 0), -w[1, 0])}, r"negative_weight: weights must be >= 0"),
            ({"track_id": lambda t: t.__setitem__(0, 10_000)}, r"unknown_key: .*\n.*missing_key: "),
            ({"track_id": lambda t: t.__setitem__(1, t[0])}, r"duplicate_key: request appears 2 times"),
            ({"uncertainty": lambda u: u.__setitem__(4, np.inf)}, r"nonfinite: uncertainty must be finite"),
        ],
        ids=["sum", "nan", "negative", "keys", "duplicate", "inf-u"],
    )
    def test_invalid_exits_2_with_the_message(self, capsys, monkeypatch, files, changes, match):
        d, sub, _ = files
        code, out, err = bench(capsys, monkeypatch, "validate", _write_bad(d, sub, **changes), "-g", d / "gt.npz")
        assert code == 2 and out == ""
        assert err.startswith("error: ") and "bad.npz" in err
        assert __import__("re").search(match, err)
        assert "Traceback" not in err

    def test_every_problem_is_listed(self, capsys, monkeypatch, files):
        d, sub, _ = files
        bad = _write_bad(d, sub, weights=lambda w: w.__imul__(np.float32(0.5)))
        code, _, err = bench(capsys, monkeypatch, "validate", bad, "-g", d / "gt.npz")
        assert code == 2
        assert "60 problem(s) (weight_sum: 60)" in err
        assert err.count("weight_sum: weights must sum to 1") == 60  # not cut after the first few

    def test_truncated_file_is_one_line(self, capsys, monkeypatch, files):
        d, _, _ = files
        data = (d / "sub.npz").read_bytes()
        (d / "cut.npz").write_bytes(data[:1000])
        code, _, err = bench(capsys, monkeypatch, "validate", d / "cut.npz", "-g", d / "gt.npz")
        assert code == 2 and err.count("\n") == 1 and "cut.npz" in err and err.startswith("error: cannot read submission")

    def test_constant_uncertainty_warns_on_stderr(self, capsys, monkeypatch, files):
        d, sub, _ = files
        bad = _write_bad(d, sub, uncertainty=lambda u: u.__setitem__(slice(None), 0.0))
        code, out, err = bench(capsys, monkeypatch, "validate", bad, "-g", d / "gt.npz")
        assert code == 0 and out.startswith("ok: 60 requests")
        assert err.startswith("warning: uncertainty is 0.0 for all 60 requests")


class TestConvert:
    def test_round_trip_through_pb(self, capsys, monkeypatch, files):
        d, sub, _ = files
        code, out, err = bench(capsys, monkeypatch, "convert", d / "sub.npz", d / "sub.pb")
        assert code == 0 and "wrote" in out and "submission, 60 requests" in out
        assert err.strip() == "note: metadata dropped: the .pb format has no place for it"
        assert bench(capsys, monkeypatch, "convert", d / "sub.pb", d / "back.npz")[0] == 0
        with np.load(d / "back.npz") as back:
            for name in ("track_id", "trajectories", "weights", "uncertainty"):
                assert np.array_equal(back[name], sub[name]), name
            assert back["scene_id"].tolist() == sub["scene_id"].tolist()

    def test_ground_truth(self, capsys, monkeypatch, files):
        d, _, gt = files
        code, out, _ = bench(capsys, monkeypatch, "convert", d / "gt.npz", d / "gt.pb")
        assert code == 0 and "ground truth, 60 requests" in out
        assert bench(capsys, monkeypatch, "validate", d / "sub.npz", "-g", d / "gt.pb")[0] == 0

    def test_invalid_input_writes_nothing(self, capsys, monkeypatch, files):
        d, sub, _ = files
        bad = _write_bad(d, sub, weights=lambda w: w.__setitem__(0, 0))
        code, _, err = bench(capsys, monkeypatch, "convert", bad, d / "bad.pb")
        assert code == 2 and "weight_sum" in err and not (d / "bad.pb").exists()

    def test_unknown_suffix(self, capsys, monkeypatch, files):
        d, _, _ = files
        code, _, err = bench(capsys, monkeypatch, "convert", d / "sub.npz", d / "sub.json")
        assert code == 2 and "must end in .npz or .pb; got '.json'" in err


def test_no_traceback_from_the_real_command(files):
    d, sub, _ = files
    bad = _write_bad(d, sub, trajectories=lambda t: t.__setitem__((2, 1, 3, 0), np.inf))
    run = subprocess.run(
        [sys.executable, "-m", "benchmark", "validate", str(bad), "--ground-truth", str(d / "gt.npz")],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2 and "Traceback" not in run.stderr + run.stdout
    assert "nonfinite: trajectories must be finite; got 1 NaN/inf value(s) [scene 'scene_0', track 3]" in run.stderr


class TestEvaluate:
    def test_table_json_and_per_request(self, capsys, monkeypatch, files):
        d, _, _ = files
        code, out, err = bench(
            capsys, monkeypatch, "evaluate", d / "sub.npz", "-g", d / "gt.npz", "--json", d / "r.json",
            "--per-request", d / "per.csv", "--resamples", "40", "--seed", "3",
        )
        assert (code, err) == (0, "")
        assert "full set (n=60)" in out and "in-distribution (n=" in out and "shifted (n=" in out
        assert "R-AUC cNLL" in out and "minFDE (m)" in out and "F1-AUC" not in out  # the compact table
        assert max(map(len, out.splitlines()[1:])) <= 100  # under the title line (two paths)
        doc = json.loads((d / "r.json").read_text())
        assert doc["seed"] == 3 and doc["config"]["n_resamples"] == 40
        assert doc["submission"]["metadata"] == {"team": "cli"}
        cnll = doc["subsets"]["full"]["metrics"]["cnll"]
        assert cnll["ci95"]["low"] < cnll["mean"] < cnll["ci95"]["high"]
        per = pd.read_csv(d / "per.csv")
        assert list(per.columns[:2]) == ["scene_id", "track_id"] and len(per) == 60

    def test_wide_table_has_every_metric(self, capsys, monkeypatch, files):
        d, _, _ = files
        code, out, err = bench(capsys, monkeypatch, "evaluate", d / "sub.npz", "-g", d / "gt.npz", "--resamples",
                               "40", "--wide")
        assert (code, err) == (0, "")
        assert "full (n=60) mean" in out and "in_distribution" in out and "shifted" in out
        assert "weighted_fde" in out and "lower" in out and "F1-AUC" in out
        assert "extensions (not in the Shifts scorer" in out
        for name in ("waymo_miss_rate_3s", "energy_score", "mode_brier", "waymo_soft_map_5s", "mode_ece",
                     "spearman_u_min_ade", "ood_pr_auc"):
            assert name in out, name

    def test_invalid_submission_exits_2_and_writes_nothing(self, capsys, monkeypatch, files):
        d, sub, _ = files
        bad = _write_bad(d, sub, weights=lambda w: w.__setitem__((5, 1), np.nan))
        code, out, err = bench(capsys, monkeypatch, "evaluate", bad, "-g", d / "gt.npz", "--json", d / "r.json")
        assert code == 2 and out == "" and "Traceback" not in err
        assert "nonfinite: weights must be finite; got 1 NaN/inf value(s) [scene 'scene_0', track 6]" in err
        assert "weight_sum" not in err  # a non-finite row is not also reported for its sum
        assert not (d / "r.json").exists()

    def test_keys_not_in_ground_truth(self, capsys, monkeypatch, files):
        d, sub, _ = files
        bad = _write_bad(d, sub, scene_id=lambda s: s.__setitem__(0, "elsewhere"))
        code, _, err = bench(capsys, monkeypatch, "evaluate", bad, "-g", d / "gt.npz")
        assert code == 2 and "2 problem(s) (unknown_key: 1, missing_key: 1)" in err

    def test_bad_output_suffix_fails_before_scoring(self, capsys, monkeypatch, files):
        d, _, _ = files
        code, _, err = bench(capsys, monkeypatch, "evaluate", d / "sub.npz", "-g", d / "gt.npz", "--per-request", d / "p.xlsx")
        assert code == 2 and err.strip().endswith("must end in .parquet or .csv; got '.xlsx'")

    def test_warning_and_opt_in_normalisation(self, capsys, monkeypatch, files):
        d, sub, _ = files
        bad = _write_bad(
            d, sub, uncertainty=lambda u: u.__setitem__(slice(None), 1.0), weights=lambda w: w.__imul__(np.float32(3))
        )
        code, _, err = bench(capsys, monkeypatch, "evaluate", bad, "-g", d / "gt.npz", "--resamples", "0")
        assert code == 2 and "weight_sum: 60" in err
        code, out, err = bench(
            capsys, monkeypatch, "evaluate", bad, "-g", d / "gt.npz", "--resamples", "0", "--normalize-weights", "sum",
            "--json", d / "n.json",
        )
        assert code == 0 and err.startswith("warning: uncertainty is 1.0 for all 60 requests")
        assert json.loads((d / "n.json").read_text())["config"]["normalize_weights"] == "sum"
