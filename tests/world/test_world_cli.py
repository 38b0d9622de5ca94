"""The CLI of the world room: thin wrappers that print and exit 2 on BenchmarkError."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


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


def _children(pid: int) -> list[int]:
    """The live child processes of ``pid`` (Linux /proc)."""
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(c) for c in (task / "children").read_text().split()]
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads /proc")
def test_sigterm_stops_a_generation_and_its_workers(tmp_path: Path):
    import signal
    import time

    out = tmp_path / "gen"
    proc = subprocess.Popen([sys.executable, "-m", "benchmark", "data", "generate", "--preset", "tiny", "--out",
                             str(out), "--workers", "2", "--no-progress"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    workers: list[int] = []
    while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
        workers = [c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()]
    assert len(workers) == 2, "the simulation workers did not start"
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143 and stderr.strip() == "interrupted; run the same command again to resume"
    time.sleep(1)
    assert not [w for w in workers if _alive(w)], "workers left running"
    assert not (out / "manifest.json").exists()  # nothing claims to be finished; a rerun resumes
