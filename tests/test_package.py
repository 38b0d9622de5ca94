import subprocess
import sys


def test_import_benchmark_does_not_import_torch():
    code = "import sys, benchmark, benchmark.cli, benchmark.formats; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_bench_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "benchmark", "--help"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "data" in out.stdout


def test_world_exports_load_lazily_without_recursion():
    code = "from benchmark.world import ensure_benchmark, default_root; print(callable(ensure_benchmark))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"


def test_atomic_writes_get_the_mode_of_an_ordinary_new_file(tmp_path):
    import os

    from benchmark.io import atomic_write_text

    atomic_write_text(tmp_path / "a.txt", "x")
    (tmp_path / "b.txt").write_text("x")
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == (tmp_path / "b.txt").stat().st_mode & 0o777
    assert os.access(tmp_path / "a.txt", os.R_OK)
