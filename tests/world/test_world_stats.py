from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmark.errors import BenchmarkError
from benchmark.world.stats import constant_velocity_errors, dataset_stats


def test_constant_velocity_errors_by_hand():
    t = np.arange(1, 26) * 0.2
    future = np.stack([10 * t, np.ones(25)], axis=1)[None]  # 10 m/s along x, 1 m to the left
    ade, fde = constant_velocity_errors(np.array([[10.0, 0.0]]), future)
    assert ade[0] == pytest.approx(1.0) and fde[0] == pytest.approx(1.0)
    ade, fde = constant_velocity_errors(np.array([[0.0, 0.0]]), future[:, :, :1].repeat(2, axis=2) * [1, 0])
    assert fde[0] == pytest.approx(50.0) and ade[0] == pytest.approx(np.mean(10 * t))


def test_stats_of_tiny(tiny_root: Path):
    frame = dataset_stats(tiny_root)
    train = frame[(frame.split == "train") & (frame.track == "Moscow")].iloc[0]
    assert train.subset == "in" and train.requests > 0 and train.cv_ade > 0
    shifted = frame[(frame.split == "development") & (frame.subset == "shifted") & (frame.track == "*")].iloc[0]
    parts = frame[(frame.split == "development") & (frame.subset == "shifted") & (frame.track != "*")]
    assert shifted.requests == parts.requests.sum()
    assert set(parts.track) <= {"Skolkovo", "Innopolis", "Modiin"}
    assert ((frame.turning >= 0) & (frame.turning <= 1)).all()


def test_stats_of_a_folder_without_splits(tmp_path: Path):
    with pytest.raises(BenchmarkError, match="no split folders"):
        dataset_stats(tmp_path)
