"""What a plain ``pip install shifts-bench`` gives: every command runs, or exits 2 saying which extra to install.

The commands run in a Python where the optional modules are not there: a ``sitecustomize`` puts None in
``sys.modules`` for each, so that ``import`` raises ModuleNotFoundError and ``importlib.util.find_spec``
answers None, as on an install without them (in every process, the scoring workers included).
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from synthetic_submissions import synthetic_arrays
from benchmark.optional import EXTRAS

ROOT = Path(__file__).resolve().parents[2]
OPTIONAL = ("matplotlib", "pyarrow", "fastparquet", "torch", "torchvision", "sumo", "sumolib", "libsumo", "cv2",
            "selenium", "scipy", "dask", "distributed", "starlette", "uvicorn", "sqlalchemy", "jinja2",
            "python_multipart", "httpx")
SITECUSTOMIZE = f"import sys\nfor name in {OPTIONAL!r}:\n    sys.modules[name] = None\n"


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A folder with a ground truth, submissions, a small dataset, and a run of ``bench`` without the extras."""
    from benchmark.data import write_dataset_split
    from synthetic_scenes import random_scene

    d = tmp_path_factory.mktemp("base")
    (d / "site").mkdir()
    (d / "site" / "sitecustomize.py").write_text(SITECUSTOMIZE)
    sub, gt = synthetic_arrays(60, 3, seed=2)
    np.savez(d / "gt.npz", **gt)
    (d / "subs").mkdir()
    np.savez(d / "subs" / "a.npz", **sub, metadata=np.array(json.dumps({"team": "base"})))
    rng = np.random.default_rng(3)
    for folder, tracks in (("train", [1, 1]), ("development", [1, 2]), ("evaluation", [1, 4])):
        write_dataset_split(d / "data", folder, [
            random_scene(rng, f"{folder[0]}{i}", n_vehicles=4, n_lanes=6, n_pedestrians=1,
                         tags={"track": t, "precipitation": 1, "day_time": 3, "season": 3})
            for i, t in enumerate(tracks)])

    def run(*args: str) -> subprocess.CompletedProcess:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(d / "site"), str(ROOT)]),
               "XDG_CACHE_HOME": str(d / "xdg"), "COLUMNS": "100"}
        return subprocess.run([sys.executable, "-m", "benchmark", *args], cwd=d, env=env, capture_output=True,
                              text=True, timeout=300)

    return d, run


def test_the_optional_modules_are_hidden(base):
    d, _ = base
    code = "import importlib.util; print([importlib.util.find_spec(m) for m in ('matplotlib', 'torch', 'cv2')])"
    env = {**os.environ, "PYTHONPATH": str(d / "site")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[None, None, None]"


WORKS = {
    "validate": ["validate", "subs/a.npz", "-g", "gt.npz"],
    "convert": ["convert", "subs/a.npz", "a.pb"],
    "evaluate": ["evaluate", "subs/a.npz", "-g", "gt.npz", "--resamples", "20", "--per-request", "p.csv"],
    "leaderboard": ["leaderboard", "subs", "-g", "gt.npz", "--n-resamples", "20", "--out", "lb", "--cache-dir", "c"],
    "data info": ["data", "info", "data"],
    "data ground-truth": ["data", "ground-truth", "data", "-o", "gt_data.npz"],
    "data stats": ["data", "stats", "data"],
    "challenge prepare": ["challenge", "prepare", "data", "--out", "public", "-g", "private.npz"],
    "help": ["--help"],
}
ADVISES = {  # command -> the extras it names
    "evaluate --per-request .parquet": (["evaluate", "subs/a.npz", "-g", "gt.npz", "--per-request", "p.parquet"],
                                        "report"),
    "evaluate without --ground-truth": (["evaluate", "subs/a.npz"], "sim"),
    "report": (["report", "subs", "-g", "gt.npz", "--n-resamples", "20", "--out", "rep"], "report"),
    "data render": (["data", "render", "data", "--scene", "e0", "--out", "x.png"], "render"),
    "data generate": (["data", "generate", "--preset", "tiny", "--out", "gen"], "sim"),
    "data generate --cluster": (["data", "generate", "--preset", "tiny", "--out", "gen", "--cluster", "auto"],
                                "sim,cluster"),
    "list baselines": (["list", "baselines"], "torch"),
    "serve": (["serve", "data", "-g", "gt.npz"], "serve"),
    "serve admin add-team": (["serve", "admin", "add-team", "data", "team a"], "serve"),
    "run-baseline": (["run-baseline", "constant_velocity", "--data", "data", "--out", "cv.npz", "--runs-dir", "runs"],
                     "torch"),
    "train-baseline": (["train-baseline", "cnn", "--data", "data", "--runs-dir", "runs"], "torch"),
    "predict": (["predict", "cnn", "--checkpoint", "runs", "--data", "data"], "torch"),
    "reproduce": (["reproduce", "--preset", "tiny", "--submissions-dir", "rs", "--out", "rr", "--runs-dir", "runs"],
                  "torch,sim,report"),
}


@pytest.mark.parametrize("name", list(WORKS))
def test_command_works_on_a_base_install(base, name):
    d, run = base
    out = run(*WORKS[name])
    assert out.returncode == 0, out.stderr
    assert "Traceback" not in out.stderr + out.stdout


def test_challenge_audit_works_on_a_base_install(base):
    d, run = base
    assert run("challenge", "prepare", "data", "--out", "audited", "-g", "audited.npz").returncode == 0
    out = run("challenge", "audit", "audited", "-g", "audited.npz", "--reference", "data", "--permutations", "50")
    assert out.returncode == 0, out.stderr
    assert "coordinates" in out.stdout and "Traceback" not in out.stderr


def test_leaderboard_cache_needs_no_pyarrow(base):
    d, run = base
    assert run(*WORKS["leaderboard"]).returncode == 0
    (entry,) = (d / "c").iterdir()
    assert sorted(p.name for p in entry.iterdir()) == [".lock", "per_request.npz", "replicates.npz", "result.json"]
    again = run(*WORKS["leaderboard"])  # read back from the cache
    assert again.returncode == 0 and (d / "lb" / "leaderboard.json").is_file()


@pytest.mark.parametrize("name", list(ADVISES))
def test_command_without_its_extra_says_what_to_install(base, name):
    d, run = base
    args, extras = ADVISES[name]
    out = run(*args)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    (line,) = out.stderr.splitlines()
    assert line.startswith("error: ") and f"pip install 'shifts-bench[{extras}]'" in line


def test_report_writes_nothing_without_matplotlib(base):
    d, run = base
    assert run(*ADVISES["report"][0]).returncode == 2
    assert not (d / "rep").exists()


def test_extras_mirror_pyproject():
    optional = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]

    def distribution(requirement: str) -> str:
        return requirement.split(";")[0].split("[")[0].split("=")[0].split(">")[0].split("<")[0].strip()

    for extra, modules in EXTRAS.items():
        assert sorted(d for _, d in modules) == sorted(distribution(r) for r in optional[extra]), extra


def test_runtime_code_imports_no_test_only_dependency():
    """scipy is in the test extra: the library and the baselines must not import it."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert not any(r.startswith("scipy") for r in project["dependencies"])
    offenders = []
    for path in [*(ROOT / "benchmark").rglob("*.py"), *(ROOT / "baselines").rglob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [f"{path.relative_to(ROOT)}:{node.lineno}" for n in names if n.split(".")[0] in ("scipy",
                                                                                                         "pytest")]
    assert offenders == []


def test_the_speed_scripts_run_on_the_all_install():
    """Every module the scripts of benchmarks/ import comes with ``pip install 'shifts-bench[all]'``."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]

    def distributions(requirements: list[str]) -> set[str]:
        found = set()
        for r in requirements:
            name = r.split(";")[0].split("[")[0].split("=")[0].split(">")[0].split("<")[0].strip()
            if name == "shifts-bench":  # an extra made of extras
                found |= distributions([d for e in r.split("[")[1].rstrip("]").split(",") for d in extras[e]])
            else:
                found.add(name)
        return found

    installed = distributions(project["dependencies"] + extras["all"])
    import_names = {d: d for d in installed} | {m: d for modules in EXTRAS.values() for m, d in modules}
    # the test fixtures the scripts put on their path (bench_serve.py's are under tests/serve/)
    fixtures = {p.stem for p in (ROOT / "tests").rglob("*.py")}
    missing = []
    for path in sorted((ROOT / "benchmarks").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            for top in {n.split(".")[0] for n in names}:
                if top and top not in sys.stdlib_module_names and top not in ("benchmark", "baselines", *fixtures) \
                        and import_names.get(top) not in installed:
                    missing.append(f"{path.name}: {top}")
    assert missing == []
