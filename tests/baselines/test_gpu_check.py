"""benchmarks/gpu_check.py on the CPU: the GPU's code path (train, stop, resume, 2 ranks, predict, score), less CUDA."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_gpu_check_passes_on_the_cpu_path(tiny_root):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "gpu_check.py"), "--device", "cpu",
                          "--data", str(tiny_root)], env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    lines = out.stdout.splitlines()
    for name in ("cnn", "vit_transformer"):
        for world in ("x1", "x2"):
            assert any(line.startswith(name) and f" {world}:" in line and "loss" in line for line in lines), out.stdout
    assert lines[-1] == "gpu check: all passed"
