"""``bench leaderboard`` and ``bench report`` end to end; errors as one line and exit code 2."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def bench(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "320", "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "benchmark", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_leaderboard_and_report_commands(benchmark_files, tmp_path):
    gt_path, folder = benchmark_files({"a.npz": (0.2, {"team": "[red]alpha[/red]"}), "b.npz": (1.5, {})})
    out = bench("leaderboard", str(folder), "--ground-truth", str(gt_path), "--n-resamples", "50",
                "--out", str(tmp_path / "lb"), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "[red]alpha[/red]" in out.stdout  # a name is never console markup
    assert "NOT comparable" in out.stdout
    assert sorted(p.name for p in (tmp_path / "lb").iterdir()) == ["leaderboard.csv", "leaderboard.json",
                                                                  "leaderboard.md"]
    assert (tmp_path / ".bench-cache").is_dir()  # default cache in the working folder
    report = bench("report", str(folder), "-g", str(gt_path), "--n-resamples", "50", "--out",
                   str(tmp_path / "rep"), cwd=tmp_path)
    assert report.returncode == 0, report.stderr
    table, wrote = report.stdout.split("wrote ")  # the ranked tables first, then where the page is
    assert "full set" in table and "R-AUC cNLL" in table and "[red]alpha[/red]" in table
    assert wrote.startswith(str(tmp_path / "rep" / "index.html"))
    assert (tmp_path / "rep" / "index.html").read_text().count('<tr data-entry="') == 3 * 2


def test_missing_ground_truth_is_one_error_line(benchmark_files, tmp_path):
    _, folder = benchmark_files({"a.npz": (0.2, {})})
    out = bench("leaderboard", str(folder), "--ground-truth", str(tmp_path / "none.npz"), cwd=tmp_path)
    assert out.returncode == 2
    assert out.stderr.strip() == f"error: ground truth {str(tmp_path / 'none.npz')!r} does not exist"
