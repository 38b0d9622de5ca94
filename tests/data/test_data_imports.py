import subprocess
import sys


def test_data_package_needs_neither_torch_nor_opencv():
    code = ("import sys, benchmark, benchmark.data, benchmark.cli.data; "
            "print('torch' in sys.modules, 'cv2' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_torch_names_load_on_demand():
    code = "import sys, benchmark.data as d; d.RequestDataset; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"
