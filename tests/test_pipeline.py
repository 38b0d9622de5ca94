"""The embedded benchmark as default ground truth, and ``bench reproduce`` end to end on the tiny preset."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from benchmark.data import ground_truth_for
from benchmark.formats import load_ground_truth, load_submission


@pytest.fixture
def tiny_copy(tiny_root, tmp_path):
    return shutil.copytree(tiny_root, tmp_path / "bench")


def test_default_ground_truth_is_the_eval_split_with_tags_and_is_written_once(tiny_copy):
    from benchmark.world.default import default_ground_truth

    path = default_ground_truth("tiny", "eval", root=tiny_copy, progress=False)
    assert path == tiny_copy / "ground_truth" / "eval.npz"
    gt, expected = load_ground_truth(path), ground_truth_for(tiny_copy, "eval")
    assert list(zip(gt.scene_id, gt.track_id)) == list(zip(expected.scene_id, expected.track_id))
    np.testing.assert_allclose(gt.trajectory, expected.trajectory)
    assert gt.is_ood.any() and not gt.is_ood.all()
    assert "track" in gt.tags
    mtime = path.stat().st_mtime_ns
    assert default_ground_truth("tiny", "eval", root=tiny_copy, progress=False) == path
    assert path.stat().st_mtime_ns == mtime  # reused, not rewritten


def test_scoring_commands_without_ground_truth_use_the_default_benchmark(monkeypatch, tmp_path):
    import benchmark.world.default as default
    from benchmark.cli import resolve_ground_truth

    asked = []
    monkeypatch.setattr(default, "default_ground_truth", lambda preset, split: asked.append((preset, split)) or tmp_path)
    assert resolve_ground_truth(None) == tmp_path
    assert asked == [("default", "eval")]
    assert resolve_ground_truth(tmp_path / "gt.npz") == tmp_path / "gt.npz"
    assert len(asked) == 1


@pytest.mark.slow
def test_reproduce_on_the_tiny_benchmark_writes_three_ranked_entries_and_a_report(tiny_copy, tmp_path):
    pytest.importorskip("torch")
    from baselines.reproduce import REFERENCE_ENTRIES, reproduce
    from benchmark.world.ladder import LEVELS

    result = reproduce(preset="tiny", root=tiny_copy, submissions_dir=tmp_path / "subs", report_dir=tmp_path / "report",
                       runs_dir=tmp_path / "runs", progress=False, ladder=True)
    # every entry on every level of the shift ladder, and the ladder in the report
    for lv in LEVELS:
        assert sorted(p.name for p in (tmp_path / "subs" / "ladder" / lv.folder).glob("*.npz")) == sorted(
            f"{e.file_stem}.npz" for e in REFERENCE_ENTRIES)
    assert {s.entry_id for s in result.ladder.scores} == {e.file_stem for e in REFERENCE_ENTRIES}
    assert [p.name for p in result.submissions] == [f"{e.file_stem}.npz" for e in REFERENCE_ENTRIES]
    gt = load_ground_truth(result.ground_truth)
    for path, entry in zip(result.submissions, REFERENCE_ENTRIES):
        sub = load_submission(path, ground_truth=gt)
        assert sub.n == gt.n and sub.metadata["method"] == entry.baseline
    assert len(result.board.entries) == 3
    html = result.report["html"].read_text(encoding="utf-8")
    for entry in REFERENCE_ENTRIES:
        assert entry.file_stem in html
    assert "Shift-severity ladder" in html
