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


def test_an_atomic_write_lands_on_the_path_asked_for_in_any_case_of_suffix(tmp_path):
    import numpy as np

    from benchmark.io import atomic_path

    with atomic_path(tmp_path / "out.NPZ") as tmp:
        np.savez(tmp, x=np.arange(3))  # np.savez adds .npz to a name that does not end in it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.NPZ"]
    assert np.load(tmp_path / "out.NPZ")["x"].tolist() == [0, 1, 2]


def test_an_atomic_write_onto_a_folder_is_one_error_naming_it(tmp_path):
    import pytest

    from benchmark.errors import BenchmarkError
    from benchmark.io import atomic_write_text

    (tmp_path / "taken").mkdir()
    with pytest.raises(BenchmarkError, match=r"cannot write .*taken: it is a folder; expected a file"):
        atomic_write_text(tmp_path / "taken", "x")
    (tmp_path / "file").write_text("x")
    with pytest.raises(BenchmarkError, match=r"cannot write .*file/inner.txt: .*file is a file, not a folder"):
        atomic_write_text(tmp_path / "file" / "inner.txt", "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "taken"]
