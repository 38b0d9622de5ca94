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
