"""The CLI of the world room: thin wrappers that print and exit 2 on BenchmarkError."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def _bench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchmark", "data", *args], capture_output=True, text=True)


def test_generate_on_a_finished_folder_prints_counts(tiny_root: Path):
    out = _bench("generate", "--preset", "tiny", "--out", str(tiny_root), "--no-progress")
    assert out.returncode == 0, out.stderr
    assert "train" in out.stdout and "evaluation" in out.stdout and "scenes/s per core" in out.stdout


def test_generate_refuses_another_seed(tiny_root: Path):
    out = _bench("generate", "--preset", "tiny", "--out", str(tiny_root), "--seed", "3", "--no-progress")
    assert out.returncode == 2
    assert "error:" in out.stderr and "asked for preset 'tiny' seed 3" in out.stderr


def test_stats_prints_a_row_per_split_and_track(tiny_root: Path, tmp_path: Path):
    csv = tmp_path / "stats.csv"
    out = _bench("stats", str(tiny_root), "--csv", str(csv))
    assert out.returncode == 0, out.stderr
    assert "cv_ade" in out.stdout and "Moscow" in out.stdout
    assert csv.read_text().splitlines()[0].startswith("split,subset,track")
