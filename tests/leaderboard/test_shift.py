"""Shift analysis pieces on hand-made per-request tables."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmark.leaderboard import ScoredEntry
from benchmark.leaderboard.shift import shifted_share, tag_tables


def entry(uncertainty, is_ood, **columns) -> ScoredEntry:
    n = len(is_ood)
    table = pd.DataFrame({"scene_id": [f"s{i // 2}" for i in range(n)], "track_id": np.arange(n),
                          "is_ood": np.asarray(is_ood, bool), "uncertainty": np.asarray(uncertainty, float),
                          "cnll": np.arange(n, dtype=float), "min_ade": np.ones(n), **columns})
    return ScoredEntry("e.npz", "e", Path("e.npz"), "0" * 64, {}, None, table)  # these read the table only


def test_constant_uncertainty_keeps_the_overall_share_whatever_the_order():
    is_ood = np.array([1, 1, 0, 0, 0, 0, 0, 1, 0, 0], bool)
    share = shifted_share(entry(np.zeros(10), is_ood), n_keep=11)
    assert share.overall == pytest.approx(0.3)
    assert np.allclose(share.curve.value, 0.3)
    assert share.curve.retained[0] == 1.0 and min(share.curve.retained) > 0  # nothing retained has no share


def test_uncertainty_that_flags_shift_rejects_shifted_first():
    is_ood = np.array([0, 1, 0, 1, 0, 0, 0, 0, 1, 0], bool)
    share = shifted_share(entry(is_ood.astype(float) + np.linspace(0, 0.1, 10), is_ood), n_keep=11)
    by_retained = dict(zip(np.round(share.curve.retained, 6), share.curve.value, strict=True))
    assert by_retained[1.0] == pytest.approx(0.3)
    assert by_retained[0.9] == pytest.approx(2 / 9)
    assert by_retained[0.7] == 0.0 and by_retained[0.1] == 0.0


def test_tag_cells_with_too_few_requests_are_hidden_but_counted():
    n = 100
    track = np.array(["Moscow"] * 80 + ["AnnArbor"] * 20)
    left = np.zeros(n, bool)
    left[:40] = True
    e = entry(np.zeros(n), track == "AnnArbor", track=track, kMoveLeft=left)
    tables = {(t.tag, t.metric): t for t in tag_tables([e], min_count=30)}
    track_table = tables["track", "cnll"]
    assert track_table.values == ("AnnArbor", "Moscow") and track_table.counts == (20, 80)
    assert track_table.shifted_counts == (20, 0)
    assert track_table.cells["e.npz"] == (None, pytest.approx(np.arange(80).mean()))
    trajectory = tables["trajectory", "cnll"]
    assert trajectory.values == ("kMoveLeft",) and trajectory.cells["e.npz"] == (pytest.approx(19.5),)
    assert tag_tables([e], min_count=50)[0].cells["e.npz"][1] is not None  # 80 >= 50
    assert tag_tables([e], min_count=81)[0].cells["e.npz"] == (None, None)
