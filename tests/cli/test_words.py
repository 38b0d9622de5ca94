"""What the commands say: help as wide as the terminal with nothing cut, one name per option, messages
that name what is wrong, entries told apart."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from benchmark.cli import main
from benchmark.cli.common import Output, check_outputs
from benchmark.errors import BenchmarkError
from synthetic_submissions import synthetic_arrays


def bench(capsys, monkeypatch, *args) -> tuple[int, str, str]:
    monkeypatch.setattr(sys, "argv", ["bench", *map(str, args)])
    with pytest.raises(SystemExit) as done:
        main()
    out = capsys.readouterr()
    return done.value.code or 0, out.out, out.err


@pytest.fixture
def files(tmp_path):
    sub, gt = synthetic_arrays(60, 3, seed=5)
    np.savez(tmp_path / "gt.npz", **gt)
    (tmp_path / "subs").mkdir()
    for name in ("a.npz", "b.npz"):  # two copies of one entry
        np.savez(tmp_path / "subs" / name, **sub, metadata=np.array(json.dumps({"team": "t", "method": "m"})))
    return tmp_path


@pytest.mark.parametrize("command", [["evaluate"], ["leaderboard"], ["data", "ground-truth"], ["run-baseline"]])
def test_help_names_every_option_whole_on_a_narrow_terminal(capsys, monkeypatch, command):
    monkeypatch.setenv("COLUMNS", "40")
    code, out, _ = bench(capsys, monkeypatch, *command, "--help")
    assert code == 0
    assert "…" not in out and "<bool>" not in out  # nothing cut; a flag takes no value
    assert "--n-resamples" not in out and "--output" not in out  # the old names are hidden
    if command != ["run-baseline"]:
        assert "--ground-truth" in out or "--out" in out


def test_resamples_is_one_option_on_every_command_and_the_old_name_still_works(capsys, monkeypatch, files):
    for name in ("--resamples", "--n-resamples"):
        code, out, err = bench(capsys, monkeypatch, "leaderboard", files / "subs", "-g", files / "gt.npz", name, "7",
                               "--no-cache", "--out", files / f"lb{name}")
        assert code == 0, err
        assert json.loads((files / f"lb{name}" / "leaderboard.json").read_text())["config"]["n_resamples"] == 7


@pytest.mark.parametrize("value", ["0", "-5"])
def test_a_leaderboard_without_resamples_is_refused(capsys, monkeypatch, files, value):
    code, out, err = bench(capsys, monkeypatch, "leaderboard", files / "subs", "-g", files / "gt.npz", "--resamples",
                           value, "--no-cache", "--out", files / "lb")
    assert code == 2 and "Traceback" not in err and "greater than or equal to 1" in err
    assert not (files / "lb").exists()


def test_two_copies_of_an_entry_are_two_named_rows(capsys, monkeypatch, files):
    code, out, err = bench(capsys, monkeypatch, "leaderboard", files / "subs", "-g", files / "gt.npz",
                           "--resamples", "5", "--no-cache", "--out", files / "lb")
    assert code == 0, err
    assert "t / m (a.npz)" in out and "t / m (b.npz)" in out


def test_a_folder_s_subfolders_are_named_as_not_searched(capsys, monkeypatch, caplog, files):
    (files / "subs" / "more").mkdir()
    code, _, err = bench(capsys, monkeypatch, "leaderboard", files / "subs", "-g", files / "gt.npz",
                         "--resamples", "5", "--no-cache", "--out", files / "lb")
    assert code == 0, err
    assert "1 subfolder(s) not searched (more)" in caplog.text  # on stderr outside the tests' log capture


def test_evaluate_without_resamples_speaks_of_no_interval_and_wide_shows_every_metric(capsys, monkeypatch, files):
    code, out, err = bench(capsys, monkeypatch, "evaluate", files / "subs" / "a.npz", "-g", files / "gt.npz",
                           "--resamples", "0", "--wide")
    assert code == 0, err
    assert "no intervals: 0 resamples" in out and "95%" not in out
    for name in ("log_likelihood", "miss_rate_2m (extension)", "brier_min_fde (extension)", "min_fde_5s (extension)"):
        assert name in out


def test_wrong_kinds_of_path_are_named(capsys, monkeypatch, files):
    code, _, err = bench(capsys, monkeypatch, "evaluate", files / "subs", "-g", files / "gt.npz")
    assert code == 2 and err.strip() == f"error: {files / 'subs'} is a folder; expected a .npz or .pb file"
    code, _, err = bench(capsys, monkeypatch, "data", "info", files / "gt.npz")
    assert code == 2 and err.startswith(f"error: {files / 'gt.npz'} is a file; expected a dataset folder")


def test_two_outputs_on_one_path_are_refused_before_anything_is_written(tmp_path):
    with pytest.raises(BenchmarkError, match=r"given to both --out and --raw") as caught:
        check_outputs(Output(tmp_path / "r.png", "--out", (".png",)), Output(tmp_path / "r.png", "--raw"),
                      Output(tmp_path / "none" / "x.npy", "--other"))
    assert "none" in str(caught.value)  # every problem at once
    assert list(tmp_path.iterdir()) == []


def test_generate_refuses_zero_workers(capsys, monkeypatch, tmp_path):
    code, _, err = bench(capsys, monkeypatch, "data", "generate", "--preset", "tiny", "--workers", "0", "--out",
                         tmp_path / "g")
    assert code == 2 and "Traceback" not in err and not (tmp_path / "g").exists()
    from benchmark.world.generate import generate

    with pytest.raises(BenchmarkError, match="workers must be at least 1; got 0"):
        generate("tiny", tmp_path / "g", workers=0)


def test_train_baseline_of_a_baseline_without_weights_says_so(capsys, monkeypatch, tmp_path):
    pytest.importorskip("torch")
    code, out, err = bench(capsys, monkeypatch, "train-baseline", "constant_velocity", "--runs-dir", tmp_path / "r")
    assert (code, err) == (0, "") and "constant_velocity has no weights to train" in out and "None" not in out


def test_cuda_is_refused_where_torch_sees_no_gpu(capsys, monkeypatch, tmp_path):
    torch = pytest.importorskip("torch")
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    code, _, err = bench(capsys, monkeypatch, "run-baseline", "constant_velocity", "--device", "cuda", "--out",
                         tmp_path / "x.npz")
    assert code == 2 and err.startswith("error: --device cuda: torch sees no CUDA GPU")
