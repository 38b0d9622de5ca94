"""Each submission is scored once per (submission, ground truth, config); a changed file is scored again."""

from __future__ import annotations

import pytest

import benchmark.evaluate
from benchmark.formats import save_ground_truth, save_submission
from benchmark.leaderboard import LeaderboardConfig, leaderboard

from lb_constructed import make_ground_truth, noisy_submission

CONFIG = LeaderboardConfig(n_resamples=50)


@pytest.fixture
def counted(monkeypatch):
    """Count calls of the real ``evaluate``."""
    calls = []
    real = benchmark.evaluate.evaluate

    def counting(submission, ground_truth, **kwargs):
        calls.append(submission.n)
        return real(submission, ground_truth, **kwargs)

    monkeypatch.setattr(benchmark.evaluate, "evaluate", counting)
    return calls


def test_second_run_reads_the_cache_and_gives_the_same_board(benchmark_files, tmp_path, counted):
    gt_path, folder = benchmark_files({"a.npz": (0.2, {}), "b.npz": (1.0, {})})
    first = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    assert len(counted) == 2
    second = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    assert len(counted) == 2
    assert second.to_json_dict()["tables"] == first.to_json_dict()["tables"]


def test_changed_submission_is_scored_again(benchmark_files, tmp_path, counted):
    gt_path, folder = benchmark_files({"a.npz": (0.2, {}), "b.npz": (1.0, {})})
    first = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    gt = make_ground_truth()
    save_submission(noisy_submission(gt, 5.0, seed=1), folder / "a.npz")  # a gets much worse
    second = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    assert len(counted) == 3  # only a.npz again
    assert [r.entry_id for r in first.tables["full"].rows] == ["a.npz", "b.npz"]
    assert [r.entry_id for r in second.tables["full"].rows] == ["b.npz", "a.npz"]


def test_changed_ground_truth_or_config_is_scored_again(benchmark_files, tmp_path, counted):
    gt_path, folder = benchmark_files({"a.npz": (0.2, {})})
    leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    leaderboard([folder], ground_truth=gt_path, config=LeaderboardConfig(n_resamples=50, seed=1),
                cache_dir=tmp_path / "cache", workers=1)
    assert len(counted) == 2
    gt = make_ground_truth()
    moved = type(gt)(gt.scene_id, gt.track_id, gt.trajectory + 0.5, gt.is_ood, gt.tags, gt.metadata)
    save_ground_truth(moved, gt_path)
    leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    assert len(counted) == 3


def test_damaged_cache_entry_is_scored_again(benchmark_files, tmp_path, counted):
    gt_path, folder = benchmark_files({"a.npz": (0.2, {})})
    leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    (result,) = (tmp_path / "cache").glob("*/result.json")
    result.write_text("{not json")
    leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    assert len(counted) == 2


def test_cached_replicates_are_kept_and_an_entry_without_them_gives_the_same_board(benchmark_files, tmp_path,
                                                                                    counted):
    gt_path, folder = benchmark_files({"a.npz": (0.2, {}), "b.npz": (1.0, {})})
    first = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    kept = sorted((tmp_path / "cache").glob("*/replicates.npz"))
    assert len(kept) == 2
    kept[0].unlink()  # as a cache entry written before replicates were kept
    second = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    assert len(counted) == 2
    assert sorted(e.replicates is None for e in second.entries) == [False, True]
    assert second.to_json_dict()["tables"] == first.to_json_dict()["tables"]


def test_entry_of_another_cache_version_is_scored_again(benchmark_files, tmp_path, counted, monkeypatch):
    import benchmark.leaderboard.cache as cache

    gt_path, folder = benchmark_files({"a.npz": (0.2, {})})
    version = cache.CACHE_VERSION
    monkeypatch.setattr(cache, "CACHE_VERSION", version - 1)  # as an older harness wrote it
    leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    monkeypatch.setattr(cache, "CACHE_VERSION", version)
    leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    assert len(counted) == 2 and len(list((tmp_path / "cache").glob("*/result.json"))) == 2


def test_cached_entry_reads_back_the_same_evaluation(benchmark_files, tmp_path):
    gt_path, folder = benchmark_files({"a.npz": (0.2, {})})
    first = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    second = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    fresh, cached = first.entries[0].result, second.entries[0].result
    assert cached.to_json_dict() == fresh.to_json_dict()
    assert cached.subsets == fresh.subsets and cached.config == fresh.config
