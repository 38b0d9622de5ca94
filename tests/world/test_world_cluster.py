"""Generation on a Dask cluster: the bytes of a local generation, and the checks that protect them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmark.errors import BenchmarkError
from benchmark.world.cluster import check_facts, connect, run_checked, worker_facts
from benchmark.world.generate import generate

distributed = pytest.importorskip("distributed", reason="generation on a cluster needs the cluster extra (dask)")

SPLITS = ("train", "development", "evaluation")


def _files(root: Path) -> dict[str, bytes]:
    out = {}
    for split in SPLITS:
        for f in sorted((root / f"{split}_pb").glob("*/*.pb")):
            out[str(f.relative_to(root))] = f.read_bytes()
        out[f"{split}_tags.txt"] = (root / f"{split}_tags.txt").read_bytes()
    return out


@pytest.mark.slow
def test_tiny_on_a_local_cluster_of_two_workers_has_the_bytes_of_a_local_generation(tiny_root: Path, tmp_path: Path):
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as lc:
        root = generate("tiny", tmp_path / "on-cluster", seed=0, cluster=lc.scheduler_address)
    files = _files(root)
    assert files == _files(tiny_root) and len(files) > 10
    manifest = json.loads((root / "manifest.json").read_text())
    assert manifest["timings"]["workers"] == 2
    assert not (root / ".staging").exists()


def test_a_worker_that_cannot_see_the_folder_is_refused(tmp_path: Path):
    staging = tmp_path / "staging"
    staging.mkdir()
    (staging / "plan.json").write_text('{"seed": 0}\n')
    client = worker_facts(staging)
    elsewhere = tmp_path / "elsewhere"
    with pytest.raises(BenchmarkError, match=r"worker on .* cannot read .*plan.json: the output folder must be on "
                                             "storage every worker reaches at the same path"):
        run_checked(print, client, elsewhere)
    elsewhere.mkdir()
    (elsewhere / "plan.json").write_text('{"seed": 1}\n')
    with pytest.raises(BenchmarkError, match=r"sees another .*plan.json"):
        run_checked(print, client, elsewhere)
    assert run_checked(len, client, staging, "abc") == 3


def test_a_worker_with_other_versions_is_refused_naming_each_difference(tmp_path: Path):
    client = {"sumo": "1.28.0", "numpy": "2.4.6", "benchmark code": "abc", "plan": "p"}
    worker = {**client, "sumo": "1.27.1", "numpy": "2.3.0"}
    with pytest.raises(BenchmarkError, match=r"worker on node7 runs sumo 1.27.1 \(client 1.28.0\), numpy 2.3.0 "
                                             r"\(client 2.4.6\): every worker needs the client's versions"):
        check_facts(client, worker, tmp_path, "node7")
    with pytest.raises(BenchmarkError, match=r"runs benchmark code def \(client abc\)"):
        check_facts(client, {**client, "benchmark code": "def"}, tmp_path, "node7")
    check_facts(client, dict(client), tmp_path, "node7")
    assert worker_facts(tmp_path)["benchmark code"] == worker_facts(tmp_path / "x")["benchmark code"] != ""


def test_an_unreachable_scheduler_is_named(tmp_path: Path):
    with pytest.raises(BenchmarkError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        with connect("tcp://127.0.0.1:9", tmp_path, timeout_s=1):
            pass


def test_auto_without_a_configured_scheduler_says_how_to_name_one(tmp_path: Path, monkeypatch):
    import dask

    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    with dask.config.set({"scheduler-address": None}):
        with pytest.raises(BenchmarkError, match="Dask's configuration names no scheduler; set DASK_SCHEDULER_ADDRESS"):
            with connect("auto", tmp_path):
                pass


def test_workers_and_cluster_together_are_refused(tmp_path: Path):
    with pytest.raises(BenchmarkError, match="workers=2 and cluster='auto' exclude each other"):
        generate("tiny", tmp_path / "x", workers=2, cluster="auto")
    assert not (tmp_path / "x").exists()
