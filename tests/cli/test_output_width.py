"""Tables read whole when stdout is not a terminal: no folded name, no cut number, 100 columns by default."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from benchmark.cli import main
from synthetic_submissions import synthetic_arrays
from benchmark.leaderboard.columns import COLUMNS, HEADLINE_COLUMNS
from benchmark.report.display import fmt

ROOT = Path(__file__).resolve().parents[2]
LONG = "shifts-bench-long-entry-name"


def bench(*args: str, cwd: Path, columns: str | None = None) -> subprocess.CompletedProcess:
    """The real command with stdout piped (as into a log), COLUMNS unset unless given."""
    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}
    if columns is not None:
        env["COLUMNS"] = columns
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "benchmark", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A ground truth and two entries: a long team name, and one 3 m off (cNLL in the hundreds)."""
    d = tmp_path_factory.mktemp("width")
    sub, gt = synthetic_arrays(240, 3, seed=4)
    np.savez(d / "gt.npz", **gt)
    (d / "subs").mkdir()
    np.savez(d / "subs" / "a.npz", **sub, metadata=np.array(json.dumps({"team": LONG})))
    far = dict(sub, trajectories=(sub["trajectories"] + np.float32(3.0)).astype(np.float32))
    np.savez(d / "subs" / "b.npz", **far, metadata=np.array(json.dumps({"team": "b-team", "method": "offset"})))
    return d


def _cells(record: dict, subset: str = "full") -> dict[str, dict[str, dict]]:
    """entry_id -> column key -> {value, low, high} of one ranked table of leaderboard.json."""
    return {row["entry_id"]: row["cells"] for row in record["tables"][subset]["rows"]}


def _shown(cell: dict) -> tuple[str, str | None]:
    value = fmt(math.nan if cell["value"] is None else cell["value"])
    interval = None if cell["low"] is None else f"[{fmt(cell['low'])}, {fmt(cell['high'])}]"
    return value, interval


def _table_lines(stdout: str) -> list[str]:
    return [line for line in stdout.splitlines() if not line.startswith("wrote ")]  # "wrote" names tmp paths


def _tables(stdout: str) -> dict[str, list[str]]:
    """Title ("full set", "in-distribution", "shifted") -> the lines of its ranked table."""
    tables: dict[str, list[str]] = {}
    current: list[str] | None = None
    for line in stdout.splitlines():
        title = line.split(" (", 1)[0]
        if line.rstrip().endswith(" requests)"):  # a title, padded to its table's width
            current = tables.setdefault(title, [])
        elif line.startswith("Reported"):
            current = None
        elif current is not None:
            current.append(line)
    return tables


def test_piped_leaderboard_fits_100_columns_with_names_and_numbers_whole(files):
    out = bench("leaderboard", "subs", "-g", "gt.npz", "--n-resamples", "40", "--out", "lb", "--no-cache",
                cwd=files)
    assert out.returncode == 0, out.stderr
    assert "\u2026" not in out.stdout  # nothing cut with an ellipsis
    assert max(len(line.rstrip()) for line in _table_lines(out.stdout)) <= 100
    record = json.loads((files / "lb" / "leaderboard.json").read_text())
    assert _cells(record)["b.npz"]["cnll"]["value"] >= 100  # a number of five characters, e.g. "112.5"
    names = {"a.npz": LONG, "b.npz": "b-team / offset"}
    tables = _tables(out.stdout)
    for subset, label in (("full", "full set"), ("in_distribution", "in-distribution"), ("shifted", "shifted")):
        block = tables[label]
        for entry_id, cells in _cells(record, subset).items():
            (row,) = [i for i, line in enumerate(block) if f" {names[entry_id]} " in f"{line} "]
            for column in HEADLINE_COLUMNS:  # the value on the name's line, its interval on the next
                value, interval = _shown(cells[column.key])
                assert f" {value}" in block[row], (column.key, value, block[row])
                assert interval is None or interval in block[row + 1], (column.key, interval, block[row + 1])
    assert "gap to leader" not in out.stdout  # the compact tables


def test_wide_leaderboard_has_every_column_one_line_per_entry(files):
    out = bench("leaderboard", "subs", "-g", "gt.npz", "--n-resamples", "40", "--out", "lb", "--no-cache", "--wide",
                cwd=files)
    assert out.returncode == 0, out.stderr
    assert "\u2026" not in out.stdout
    for header in ("gap to leader", "sig.", "OOD ROC-AUC", "miss rate 2 m", "F1-AUC weightedADE"):
        assert header in out.stdout
    cells = _cells(json.loads((files / "lb" / "leaderboard.json").read_text()))
    line = next(line for line in out.stdout.splitlines() if f" {LONG} " in line)
    for column in COLUMNS:
        value, interval = _shown(cells["a.npz"][column.key])
        assert (value if interval is None else f"{value} {interval}") in line, column.key


def test_narrow_columns_never_fold_a_name_or_cut_a_number(files):
    out = bench("leaderboard", "subs", "-g", "gt.npz", "--n-resamples", "40", "--out", "lb", "--no-cache",
                cwd=files, columns="50")
    assert out.returncode == 0, out.stderr
    assert "\u2026" not in out.stdout
    lines = out.stdout.splitlines()
    assert any(f" {LONG} " in f"{line} " for line in lines) and any(" b-team / offset " in line for line in lines)
    assert max(map(len, lines)) > 50  # the table ran past COLUMNS rather than fold


def test_piped_evaluate_fits_100_columns(files):
    out = bench("evaluate", "subs/b.npz", "-g", "gt.npz", "--resamples", "40", "--json", "r.json", cwd=files)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "subs/b.npz vs gt.npz"
    assert max(map(len, lines)) <= 100 and "\u2026" not in out.stdout
    record = json.loads((files / "r.json").read_text())
    for subset in ("full", "in_distribution", "shifted"):
        cnll = record["subsets"][subset]["metrics"]["cnll"]
        shown = f"{cnll['mean']:.4g} [{cnll['ci95']['low']:.4g}, {cnll['ci95']['high']:.4g}]"
        assert shown in next(line for line in lines if line.startswith("cNLL")), subset


def test_reproduce_prints_the_compact_tables_whole(files, capsys, monkeypatch):
    from benchmark.leaderboard import LeaderboardConfig, leaderboard

    board = leaderboard([files / "subs"], ground_truth=files / "gt.npz", config=LeaderboardConfig(n_resamples=30),
                        cache_dir=None, workers=1)
    fake = SimpleNamespace(board=board, report={"html": files / "rep" / "index.html"})
    monkeypatch.setattr("baselines.reproduce.reproduce", lambda **kwargs: fake)
    monkeypatch.delenv("COLUMNS", raising=False)
    monkeypatch.setattr(sys, "argv", ["bench", "reproduce", "--preset", "tiny"])
    with pytest.raises(SystemExit) as caught:
        main()
    out = capsys.readouterr().out
    assert caught.value.code == 0
    assert f" {LONG} " in out and "\u2026" not in out
    assert max(len(line.rstrip()) for line in _table_lines(out)) <= 100


@pytest.mark.parametrize("command,sentence", [
    (["reproduce"], "Exits with 3 when a baseline's submission was rejected"),
    (["data", "stats"], "layout families, junction controls, lanes, widths and speed limits"),
])
def test_help_paragraphs_wrap_at_the_terminal_width_not_the_source_width(tmp_path, command, sentence):
    wide = bench(*command, "--help", cwd=tmp_path, columns="240")
    assert wide.returncode == 0, wide.stderr
    assert sentence in wide.stdout  # one line on a wide terminal, not broken where the source breaks it
