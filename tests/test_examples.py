"""The README's "Scoring your own model" script, as a newcomer runs it: on the embedded benchmark and on a
dataset folder in the Shifts download's layout (the tiny preset stands in for both)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

from benchmark.data import ground_truth_for
from benchmark.formats import load_submission

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "examples" / "score_my_model.py"


def _run(*args: str, cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, **(env or {}), "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=600)


def _check(out: subprocess.CompletedProcess, submission: Path, dataset: Path) -> None:
    assert out.returncode == 0, out.stderr
    ground_truth = ground_truth_for(dataset, "eval")
    submission_read = load_submission(submission, ground_truth=ground_truth)  # a valid submission of every request
    assert submission_read.metadata == {"team": "me", "method": "my model"}
    lines = dict(line.split(": ", 1) for line in out.stdout.splitlines() if ": " in line)
    assert lines["full"].startswith(f"{ground_truth.n} requests, R-AUC cNLL ")
    assert {"in_distribution", "shifted"} <= set(lines)
    assert out.stdout.rstrip().endswith(f"wrote {submission.name}")


def test_the_readme_shows_the_script_as_it_is():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Scoring your own model", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert SCRIPT.read_text(encoding="utf-8") in blocks


def test_own_model_on_the_embedded_benchmark(tiny_root, tmp_path):
    from benchmark.world.presets import DATA_VERSION

    cache = tmp_path / "cache"  # the embedded benchmark's folder, already simulated
    shutil.copytree(tiny_root, cache / "shifts-bench" / f"tiny-v{DATA_VERSION}")
    out = _run("--preset", "tiny", "--out", "my_model.npz", cwd=tmp_path, env={"XDG_CACHE_HOME": str(cache)})
    _check(out, tmp_path / "my_model.npz", cache / "shifts-bench" / f"tiny-v{DATA_VERSION}")


def test_own_model_on_a_shifts_download_folder(tiny_root, tmp_path):
    download = shutil.copytree(tiny_root, tmp_path / "shifts",  # the download's layout: scenes and tags only
                               ignore=shutil.ignore_patterns("manifest.json", ".bench-cache", "ground_truth"))
    out = _run("--data", str(download), "--split", "eval", "--out", "my_model.npz", cwd=tmp_path)
    _check(out, tmp_path / "my_model.npz", download)
