"""The shift analysis selects from the evaluations: per-tag tables from the breakdown, sampled curves."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.evaluate import evaluate
from benchmark.formats import ground_truth_from_arrays, validate_submission
from benchmark.leaderboard.entries import ScoredEntry
from benchmark.leaderboard.shift import shifted_share, tag_tables
from synthetic_submissions import synthetic_arrays


def entry(tags: dict[str, np.ndarray], is_ood: np.ndarray) -> ScoredEntry:
    sub, gt = synthetic_arrays(len(is_ood), 3, n_scenes=len(is_ood) // 2, seed=1)
    gt = {**gt, "is_ood": is_ood, **{f"tag_{k}": v for k, v in tags.items()}}
    result = evaluate(validate_submission(sub).raise_if_invalid(), ground_truth_from_arrays(gt), n_resamples=0)
    return ScoredEntry("e.npz", "e", None, "0" * 64, {}, result)


def test_tag_cells_with_too_few_requests_are_hidden_but_counted():
    n = 100
    track = np.array(["Moscow"] * 80 + ["AnnArbor"] * 20)
    left = np.zeros(n, bool)
    left[:40] = True
    e = entry({"track": track, "kMoveLeft": left}, track == "AnnArbor")
    cnll = e.result.per_request["cnll"].to_numpy()
    tables = {(t.tag, t.metric): t for t in tag_tables([e], min_count=30)}
    track_table = tables["track", "cnll"]
    assert track_table.values == ("AnnArbor", "Moscow") and track_table.counts == (20, 80)
    assert track_table.shifted_counts == (20, 0)
    assert track_table.cells["e.npz"] == (None, pytest.approx(cnll[:80].mean()))
    trajectory = tables["trajectory", "cnll"]
    assert trajectory.values == ("kMoveLeft",) and trajectory.cells["e.npz"] == (pytest.approx(cnll[:40].mean()),)
    assert tag_tables([e], min_count=50)[0].cells["e.npz"][1] is not None  # 80 >= 50
    assert tag_tables([e], min_count=81)[0].cells["e.npz"] == (None, None)


def test_shifted_share_is_sampled_without_the_empty_end():
    is_ood = np.zeros(40, bool)
    is_ood[:12] = True
    share = shifted_share(entry({}, is_ood), n_keep=11)
    assert share.overall == pytest.approx(0.3)
    assert share.curve.retained[0] == 1.0 and min(share.curve.retained) > 0  # nothing retained has no share
    assert len(share.curve.value) == 10


def test_a_cached_breakdown_gives_the_same_tables():
    from dataclasses import replace

    from benchmark.results import EvaluationResult

    track = np.array(["Moscow"] * 60 + ["TelAviv"] * 40)
    fresh = entry({"track": track, "kTurnRight": track == "TelAviv"}, track == "TelAviv")
    read_back = EvaluationResult.from_json_dict(fresh.result.to_json_dict(), fresh.result.per_request)
    cached = replace(fresh, entry_id="cached.npz", result=read_back)  # its tag values come back as text
    for table in tag_tables([fresh, cached], min_count=1):
        assert table.cells["e.npz"] == table.cells["cached.npz"], (table.tag, table.metric)
