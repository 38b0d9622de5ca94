"""Two CPU ranks (gloo, launched by torchrun) train to the same weights as one process with the same global batch."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from baselines.checkpoint import load_checkpoint
from baselines.train import train

import ddp_worker


def _torchrun(out_dir, *args):
    env = {**os.environ, "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([str(Path(__file__).resolve().parents[2]), os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
               str(Path(ddp_worker.__file__)), str(out_dir), *map(str, args)]
    out = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-4000:]


@pytest.mark.slow
def test_two_gloo_ranks_match_one_process(tmp_path):
    _torchrun(tmp_path / "ddp")
    distributed = load_checkpoint(tmp_path / "ddp" / "last.pt")

    spec, config, data = ddp_worker.job()
    single = train(spec.factory(config, 0), config.train, data, out_dir=tmp_path / "single", seed=0)
    reference = load_checkpoint(single.last_path)

    assert distributed["step"] == reference["step"] == 8  # 2 epochs x 64 / 16
    assert distributed["optimizer_kind"] == reference["optimizer_kind"] == "sgd"
    for key, value in reference["model"].items():
        torch.testing.assert_close(distributed["model"][key], value, rtol=1e-4, atol=1e-5, msg=key)
    for a, b in zip(distributed["history"], reference["history"]):
        assert a["loss"] == pytest.approx(b["loss"], rel=1e-4)
        assert a["uncertainty_rmse"] == pytest.approx(b["uncertainty_rmse"], rel=1e-4)


@pytest.mark.slow
def test_a_two_rank_run_resumes_in_one_process(tmp_path):
    _torchrun(tmp_path / "run", 1)  # both ranks stop after epoch 1, as on a lost machine
    assert load_checkpoint(tmp_path / "run" / "last.pt")["epoch"] == 1
    spec, config, data = ddp_worker.job()
    resumed = train(spec.factory(config, 0), config.train, data, out_dir=tmp_path / "run", seed=0)
    assert resumed.resumed_epochs == 1 and len(resumed.history) == 2
    single = train(spec.factory(config, 0), config.train, data, out_dir=tmp_path / "single", seed=0)
    a, b = load_checkpoint(resumed.last_path), load_checkpoint(single.last_path)
    assert a["step"] == b["step"] == 8 and a["optimizer_kind"] == b["optimizer_kind"] == "sgd"
    for key, value in b["model"].items():
        torch.testing.assert_close(a["model"][key], value, rtol=1e-4, atol=1e-5, msg=key)
