"""Each submission is scored once per (submission, ground truth, config); a changed file is scored again."""

from __future__ import annotations

import pickle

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


def test_cached_replicates_are_kept_and_an_entry_that_lost_them_is_scored_again(benchmark_files, tmp_path, counted):
    gt_path, folder = benchmark_files({"a.npz": (0.2, {}), "b.npz": (1.0, {})})
    first = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    kept = sorted((tmp_path / "cache").glob("*/replicates.npz"))
    assert len(kept) == 2
    kept[0].unlink()  # a damaged entry: the paired comparisons need its replicates
    second = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    assert len(counted) == 3
    assert all(e.replicates is not None for e in second.entries)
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


def test_key_follows_the_scoring_code(tmp_path):
    """Editing a metric module changes the digest in the key; editing the report does not."""
    import shutil
    from pathlib import Path

    import benchmark.leaderboard.cache as cache
    from benchmark.provenance import source_digest

    copy = tmp_path / "benchmark"
    shutil.copytree(Path(cache.__file__).resolve().parents[1], copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert source_digest(copy, cache.SCORING_SOURCES) == cache.scoring_code_digest()
    with (copy / "report" / "html.py").open("a") as f:
        f.write("\n# a rendering change\n")
    assert source_digest(copy, cache.SCORING_SOURCES) == cache.scoring_code_digest()
    retention = copy / "metrics" / "retention.py"
    assert "np.mean(e)) / 2.0" in retention.read_text()
    retention.write_text(retention.read_text().replace("np.mean(e)) / 2.0", "np.mean(e)) / 3.0", 1))
    assert source_digest(copy, cache.SCORING_SOURCES) != cache.scoring_code_digest()


def test_entry_scored_by_other_code_is_scored_again(benchmark_files, tmp_path, counted, monkeypatch):
    import benchmark.leaderboard.cache as cache

    gt_path, folder = benchmark_files({"a.npz": (0.2, {})})
    digest = cache.scoring_code_digest()
    monkeypatch.setattr(cache, "scoring_code_digest", lambda: "0" * 64)  # as the scorer before a fix scored it
    leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    monkeypatch.setattr(cache, "scoring_code_digest", lambda: digest)
    leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    assert len(counted) == 2 and len(list((tmp_path / "cache").glob("*/result.json"))) == 2


def test_cached_entry_reads_back_the_same_evaluation(benchmark_files, tmp_path):
    gt_path, folder = benchmark_files({"a.npz": (0.2, {})})
    first = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    second = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "cache", workers=1)
    fresh, cached = first.entries[0].result, second.entries[0].result
    assert cached.to_json_dict() == fresh.to_json_dict()
    assert cached.subsets == fresh.subsets and cached.config == fresh.config


def test_a_run_waits_for_the_entry_another_run_is_scoring(benchmark_files, tmp_path, caplog):
    import subprocess
    import sys
    import threading
    import time

    from benchmark.leaderboard.cache import LOCK_FILE, ScoreCache

    # a real scored entry, taken from a cache one run filled
    gt_path, folder = benchmark_files({"a.npz": (0.2, {"team": "first"})})
    leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=tmp_path / "filled", workers=1)
    (filled_key,) = [p.name for p in (tmp_path / "filled").iterdir() if p.is_dir()]
    first = ScoreCache(tmp_path / "filled").get(filled_key)
    cache, key = ScoreCache(tmp_path / "cache"), "ab" * 32
    (tmp_path / "cache" / key).mkdir(parents=True)
    # another process holds the entry's lock for two seconds, then stores its score and lets go
    holder = subprocess.Popen([sys.executable, "-c", (
        "import fcntl, pickle, sys, time\n"
        "from benchmark.leaderboard.cache import ScoreCache\n"
        f"f = open({str(tmp_path / 'cache' / key / LOCK_FILE)!r}, 'a+'); fcntl.flock(f, fcntl.LOCK_EX)\n"
        "f.write('process 4242'); f.flush(); print('locked', flush=True); time.sleep(2)\n"
        f"ScoreCache({str(tmp_path / 'cache')!r}).put({key!r}, pickle.loads(sys.stdin.buffer.read()))\n")],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=False, env=_env())
    # the pickled entry is larger than a pipe holds: the holder reads it only after its sleep
    feeder = threading.Thread(target=lambda: (holder.stdin.write(pickle.dumps(first)), holder.stdin.close()))
    feeder.start()
    assert holder.stdout.readline().strip() == b"locked"
    started = time.perf_counter()
    with caplog.at_level("WARNING"):
        got = cache.get_or_score(key, lambda: pytest.fail("the entry was scored twice"))
    waited = time.perf_counter() - started
    feeder.join()
    assert holder.wait() == 0
    assert waited >= 1.5
    assert got.metadata == first.metadata and got.result.to_json_dict() == first.result.to_json_dict()
    assert f"cache entry {key[:12]} is being scored by process 4242; waiting for it" in caplog.text


def test_two_runs_at_once_share_the_cache_and_write_the_same_bytes(benchmark_files, tmp_path):
    import subprocess
    import sys

    gt_path, folder = benchmark_files({"a.npz": (0.2, {}), "b.npz": (1.0, {}), "c.npz": (0.5, {})})
    runs = [subprocess.Popen([sys.executable, "-m", "benchmark", "leaderboard", str(folder), "--ground-truth",
                              str(gt_path), "--n-resamples", "50", "--cache-dir", str(tmp_path / "cache"),
                              "--out", str(tmp_path / f"lb{i}")], cwd=tmp_path, env=_env(), text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE) for i in range(2)]
    for run in runs:
        _, stderr = run.communicate(timeout=300)
        assert run.returncode == 0, stderr
    outputs = [sorted((tmp_path / f"lb{i}").iterdir()) for i in range(2)]
    assert [p.name for p in outputs[0]] == [p.name for p in outputs[1]] == ["leaderboard.csv", "leaderboard.json",
                                                                            "leaderboard.md"]
    for one, other in zip(*outputs):
        assert one.read_bytes() == other.read_bytes(), one.name
    entries = sorted(p for p in (tmp_path / "cache").iterdir())
    assert len(entries) == 3
    for entry in entries:  # each entry complete, no temporary file left
        assert sorted(p.name for p in entry.iterdir()) == [".lock", "per_request.npz", "replicates.npz", "result.json"]


def _env() -> dict[str, str]:
    import os
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[2])
    return {**os.environ, "COLUMNS": "320", "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
