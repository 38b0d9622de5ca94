"""Fixtures of the leaderboard tests."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from lb_constructed import make_ground_truth, noisy_submission


@pytest.fixture
def benchmark_files(tmp_path: Path) -> Callable[..., tuple[Path, Path]]:
    """Write a ground truth and submissions of given noise levels; returns (gt path, submissions folder)."""
    from benchmark.formats import save_ground_truth, save_submission

    def make(entries: dict[str, tuple[float, dict]], informative: bool = True) -> tuple[Path, Path]:
        gt = make_ground_truth()
        gt_path = tmp_path / "gt.npz"
        save_ground_truth(gt, gt_path)
        folder = tmp_path / "submissions"
        folder.mkdir(exist_ok=True)
        for i, (file_name, (noise, metadata)) in enumerate(entries.items()):
            save_submission(noisy_submission(gt, noise, seed=100 + i, metadata=metadata, informative=informative),
                            folder / file_name)
        return gt_path, folder

    return make
