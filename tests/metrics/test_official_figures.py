"""The scorer against figures the Shifts devkit itself computed on one fixed case.

``tests/fixtures/official-metrics/`` holds a synthetic case (``case.npz``) and what the devkit's
``evaluate_submission_with_proto`` and ``sdc/assessment.py`` computed on it (``official.json``; see its
README). The case is written as a submission and a ground-truth ``.npz`` and scored by
:func:`benchmark.evaluate.evaluate_files`, the path ``bench evaluate`` takes. Every figure of the file
that the evaluation reports is compared to 1e-6 relative; the few it does not report are explained
where they are checked.

The devkit rounds every coordinate, weight and uncertainty to float32 on the way through its
protobuf messages; the submission format is float32 too, and the ground truth is written as float32
here so that both sides score the same numbers.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmark import metrics
from benchmark.evaluate import evaluate_files

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "official-metrics"
REL = 1e-6
ABS = 1e-12  # for the figures that are exactly 0 (row 7's minADE, the curve's last point)
SUBSETS = {"all": "full", "in": "in_distribution", "shifted": "shifted"}  # the devkit's name -> the harness's
METRIC = {"corrected_nll": "cnll"}  # the devkit's per-request names that differ from the harness's
# the devkit's aggregate -> the MetricSummary field that reports it
STATISTICS = {"mean": "mean", "r_auc": "r_auc", "random_r_auc": "r_auc_random", "ideal_r_auc": "r_auc_optimal",
              "rejection_ratio": "prr", "fbeta_auc": "f_auc", "f95": "f95"}
HIGHER_IS_BETTER = "log_likelihood"


def _close(found: np.ndarray | float, official: np.ndarray | float) -> np.ndarray:
    found, official = np.asarray(found, np.float64), np.asarray(official, np.float64)
    return np.abs(found - official) <= REL * np.abs(official) + ABS


@pytest.fixture(scope="module")
def official() -> dict:
    return json.loads((FIXTURE / "official.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def scored(tmp_path_factory: pytest.TempPathFactory):
    """The case scored by the harness, F-beta on every lower-is-better official metric (as the devkit does)."""
    case = np.load(FIXTURE / "case.npz")
    n = case["gt"].shape[0]
    keys = {"scene_id": np.array([f"scene-{i // 3:04d}" for i in range(n)]), "track_id": np.arange(n, dtype=np.int64)}
    folder = tmp_path_factory.mktemp("official")
    np.savez(folder / "submission.npz", **keys, trajectories=case["preds"].astype(np.float32),
             weights=case["weights"].astype(np.float32), uncertainty=case["uncertainty"].astype(np.float32))
    np.savez(folder / "ground_truth.npz", **keys, trajectory=case["gt"].astype(np.float32), is_ood=case["is_ood"])
    f_metrics = tuple(m for m in metrics.OFFICIAL_METRICS if m != HIGHER_IS_BETTER)
    return evaluate_files(folder / "submission.npz", folder / "ground_truth.npz", n_resamples=0, f_metrics=f_metrics)


def test_the_case_is_read_in_input_order(scored, official):
    assert official["n_evaluated"] == len(scored.per_request) == 3000
    assert official["per_request"]["input_index"] == list(range(3000))
    assert not official["dropped_indices"] and not official["invalid_requests"]
    np.testing.assert_array_equal(scored.per_request["is_ood"].to_numpy(), official["per_request"]["is_ood"])


@pytest.mark.parametrize("name", ["avg_ade", "avg_fde", "min_ade", "min_fde", "top1_ade", "top1_fde", "weighted_ade",
                                  "weighted_fde", "log_likelihood", "corrected_nll", "uncertainty_as_submitted"])
def test_per_request_values(scored, official, name):
    column = {"uncertainty_as_submitted": "uncertainty"}.get(name, METRIC.get(name, name))
    found = scored.per_request[column].to_numpy(np.float64)
    close = _close(found, official["per_request"][name])
    assert close.all(), f"{name}: rows {np.flatnonzero(~close)[:10].tolist()} differ from the devkit's"


def test_top1_ties_take_the_devkit_mode(scored, official):
    """On a tie for the largest weight the devkit took the lowest mode index, as the harness does."""
    for tie in official["top1_ties"]:
        row = scored.per_request.iloc[tie["index"]]
        assert tie["official_top1_ade"] == tie["lowest_index_top1_ade"]
        assert _close(row["top1_ade"], tie["official_top1_ade"]) and _close(row["top1_fde"], tie["official_top1_fde"])


def _rows(scored, subset: str) -> np.ndarray:
    """(N,) bool: the requests of the devkit's ``subset``."""
    is_ood = scored.per_request["is_ood"].to_numpy(bool)
    return np.ones_like(is_ood) if subset == "all" else is_ood == (subset == "shifted")


def _comparable():
    """(devkit subset, devkit statistic, metric) of every aggregate the evaluation reports."""
    doc = json.loads((FIXTURE / "official.json").read_text(encoding="utf-8"))
    return [(subset, statistic, name) for subset in SUBSETS for statistic in STATISTICS
            for name in doc["subsets"][subset][statistic] if name != HIGHER_IS_BETTER or statistic == "mean"]


@pytest.mark.parametrize(("subset", "statistic", "name"), _comparable())
def test_aggregates(scored, official, subset, statistic, name):
    summary = scored.subsets[SUBSETS[subset]].metrics[METRIC.get(name, name)]
    found = getattr(summary, STATISTICS[statistic])
    want = official["subsets"][subset][statistic][name]
    assert found is not None and _close(found, want), f"{subset} {statistic} {name}: {found} != devkit {want}"


@pytest.mark.parametrize("subset", SUBSETS)
def test_subset_sizes(scored, official, subset):
    assert scored.subsets[SUBSETS[subset]].n == official["subsets"][subset]["n"]


@pytest.mark.parametrize("subset", SUBSETS)
def test_cnll_retention_curve(scored, official, subset):
    """The whole curve, point by point: the leaderboard draws it with ``metrics.retention_curve``."""
    table, rows = scored.per_request, _rows(scored, subset)
    curve = metrics.retention_curve(table["cnll"].to_numpy(np.float64)[rows],
                                    table["uncertainty"].to_numpy(np.float64)[rows])
    want = np.asarray(official["subsets"][subset]["retention_curve_corrected_nll"])
    assert curve.shape == want.shape and _close(curve, want).all()
    assert _close(scored.subsets[SUBSETS[subset]].metrics["cnll"].r_auc, want.mean())


@pytest.mark.parametrize("subset", SUBSETS)
def test_log_likelihood_retention_is_not_reported(scored, official, subset):
    """Not comparable through the evaluation: the devkit runs its retention and F-beta code on the
    log-likelihood as if it were an error (lower better, a rejected request counting 0, acceptable when
    <= 1.0), but log-likelihood is higher-is-better, so those figures rank nothing; the evaluation
    reports none of them (null). The metric functions, given the same numbers, give the devkit's figures."""
    summary = scored.subsets[SUBSETS[subset]].metrics[HIGHER_IS_BETTER]
    assert (summary.r_auc, summary.r_auc_random, summary.r_auc_optimal, summary.prr, summary.f_auc) == (None,) * 5
    table, rows = scored.per_request, _rows(scored, subset)
    ll, u = table[HIGHER_IS_BETTER].to_numpy(np.float64)[rows], table["uncertainty"].to_numpy(np.float64)[rows]
    f = metrics.f_beta_retention(ll, u)
    found = {"r_auc": metrics.r_auc(ll, u), "random_r_auc": metrics.r_auc_random(ll),
             "ideal_r_auc": metrics.r_auc_optimal(ll), "rejection_ratio": metrics.prediction_rejection_ratio(ll, u),
             "fbeta_auc": f.f_auc, "f95": f.f95}
    for statistic, value in found.items():
        assert _close(value, official["subsets"][subset][statistic][HIGHER_IS_BETTER]), statistic


@pytest.mark.parametrize("subset", SUBSETS)
def test_ungrouped_r_auc_is_a_diagnostic(scored, official, subset):
    """Not comparable: ``diag_r_auc_ungrouped_corrected_nll`` is the R-AUC with equal uncertainties left
    ungrouped (in input order), written by the fixture's maker to show what the ties change. The devkit
    groups them, as the harness does (docs/metrics.md); the case's ties make the two differ."""
    ungrouped = official["subsets"][subset]["diag_r_auc_ungrouped_corrected_nll"]
    assert not _close(scored.subsets[SUBSETS[subset]].metrics["cnll"].r_auc, ungrouped)
