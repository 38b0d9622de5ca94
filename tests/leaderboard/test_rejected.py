"""One bad submission does not sink the leaderboard: the valid ones are ranked, the bad ones listed everywhere."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmark.leaderboard import LeaderboardConfig, RejectedSubmissionsError, leaderboard
from benchmark.report.html import render_html
from benchmark.report.terminal import rejected_lines
from benchmark.report.writers import render_csv, render_json, render_markdown, write_tables

ROOT = Path(__file__).resolve().parents[2]
CONFIG = LeaderboardConfig(n_resamples=30)
HOSTILE = "<b onclick=x>bad.npz"  # a participant's file name, shown in every output


def _zero_requests(path: Path) -> None:
    np.savez(path, scene_id=np.array([], dtype=str), track_id=np.zeros(0, np.int64),
             trajectories=np.zeros((0, 3, 25, 2), np.float32), weights=np.zeros((0, 3), np.float32),
             uncertainty=np.zeros(0, np.float32))


@pytest.fixture
def mixed(benchmark_files):
    """Two good entries, then a truncated, an empty, an empty .pb, a zero-request file and an empty hostile name."""
    gt_path, folder = benchmark_files({"a.npz": (0.2, {"team": "shifts-bench-long-entry-name"}), "b.npz": (1.0, {})})
    (folder / "cut.npz").write_bytes((folder / "a.npz").read_bytes()[:1000])
    (folder / "empty.npz").write_bytes(b"")
    (folder / "empty.pb").write_bytes(b"")
    _zero_requests(folder / "zero.npz")
    (folder / HOSTILE).write_bytes(b"")
    return gt_path, folder


BAD = sorted(["cut.npz", "empty.npz", "empty.pb", "zero.npz", HOSTILE])


def test_valid_entries_are_ranked_and_bad_ones_kept_with_reasons(mixed):
    gt_path, folder = mixed
    board = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=None, workers=1)
    assert [row.entry_id for row in board.tables["full"].rows] == ["a.npz", "b.npz"]
    assert [r.entry_id for r in board.rejected] == BAD  # in the order given (a folder's files sorted)
    reasons = {r.entry_id: r.reasons for r in board.rejected}
    assert reasons["empty.npz"] == (f"cannot read submission {folder.resolve() / 'empty.npz'}: the file is empty "
                                    "(0 bytes)",)
    assert reasons["empty.pb"][0].endswith("empty.pb: the file is empty (0 bytes)")
    assert "cut.npz" in reasons["cut.npz"][0] and "cannot read submission" in reasons["cut.npz"][0]
    assert "zero.npz" in " ".join(reasons["zero.npz"])  # whatever the checker says, it names the file
    assert {r.entry_id: r.sha256 is not None for r in board.rejected} == {name: True for name in BAD}


def test_parallel_scoring_rejects_the_same(mixed):
    gt_path, folder = mixed
    serial = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=None, workers=1)
    parallel = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=None, workers=2)
    assert parallel.rejected == serial.rejected
    assert parallel.to_json_dict()["tables"] == serial.to_json_dict()["tables"]


def test_a_rejected_file_is_not_cached_and_a_fixed_one_is_ranked(mixed, tmp_path):
    gt_path, folder = mixed
    cache = tmp_path / "cache"
    leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=cache, workers=1)
    assert len(list(cache.glob("*/result.json"))) == 2
    (folder / "cut.npz").write_bytes((folder / "b.npz").read_bytes())  # the participant uploads it again, whole
    board = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=cache, workers=1)
    assert "cut.npz" in [e.entry_id for e in board.entries] and "cut.npz" not in [r.entry_id for r in board.rejected]


def test_every_output_lists_the_rejected_with_reasons(mixed):
    gt_path, folder = mixed
    board = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=None, workers=1)
    rows = list(csv.DictReader(io.StringIO(render_csv(board))))
    assert [r["entry_id"] for r in rows if r["subset"] == "rejected"] == BAD
    by_id = {r["entry_id"]: r for r in rows if r["subset"] == "rejected"}
    assert by_id["empty.npz"]["rejected_reason"].endswith("the file is empty (0 bytes)")
    assert by_id["empty.npz"]["rank"] == "" and by_id["empty.npz"]["r_auc_cnll (lower is better)"] == ""
    assert {r["rank"] for r in rows if r["subset"] == "full"} == {"1", "2"}  # ranks stay integers
    assert all(r["rejected_reason"] == "" for r in rows if r["subset"] != "rejected")

    record = json.loads(render_json(board))
    assert [r["entry_id"] for r in record["rejected"]] == BAD
    assert record["rejected"][BAD.index("empty.npz")]["reasons"][0].endswith("the file is empty (0 bytes)")
    assert [e["entry_id"] for e in record["entries"]] == ["a.npz", "b.npz"]

    markdown = render_markdown(board)
    section = markdown.split("## Rejected submissions", 1)[1].split("## Reported", 1)[0]
    assert "empty\\.npz" in section and "the file is empty \\(0 bytes\\)" in section
    assert "&lt;b onclick=x&gt;bad\\.npz" in section and "<b " not in markdown

    page = render_html(board)
    assert page.count('<tr data-rejected="') == len(BAD)
    assert page.count('<tr data-entry="') == 3 * 2  # the ranked tables hold the valid entries only
    assert "the file is empty (0 bytes)" in page and "<b onclick" not in page
    assert "&lt;b onclick=x&gt;bad.npz" in page

    lines = rejected_lines(board)
    assert lines[0] == f"rejected, not ranked ({len(BAD)} of {len(BAD) + 2} submissions):"
    assert any(line.startswith("  empty.npz: cannot read submission") for line in lines)


def test_strict_raises_listing_every_rejected(mixed):
    gt_path, folder = mixed
    with pytest.raises(RejectedSubmissionsError, match=r"^5 of 7 submissions rejected; nothing ranked") as caught:
        leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=None, workers=1, strict=True)
    assert [r.entry_id for r in caught.value.rejected] == BAD
    assert "  empty.npz: cannot read submission" in str(caught.value)


def test_nothing_valid_raises_listing_every_rejected(tmp_path, benchmark_files):
    gt_path, folder = benchmark_files({})
    (folder / "empty.npz").write_bytes(b"")
    with pytest.raises(RejectedSubmissionsError, match=r"no submission could be scored: all 1 were rejected\n"
                                                       r"  empty\.npz: cannot read submission .*empty\.npz: the file "):
        leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=None, workers=1)


def test_write_tables_writes_the_rejected_too(mixed, tmp_path):
    gt_path, folder = mixed
    board = leaderboard([folder], ground_truth=gt_path, config=CONFIG, cache_dir=None, workers=1)
    paths = write_tables(board, tmp_path / "out")
    assert "empty.npz" in paths["csv"].read_text() and "Rejected submissions" in paths["md"].read_text()
    assert len(json.loads(paths["json"].read_text())["rejected"]) == len(BAD)


def bench(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """The real command with stdout and stderr piped, as in a log."""
    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "benchmark", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_leaderboard_command_ranks_lists_and_exits_3(mixed, tmp_path):
    gt_path, folder = mixed
    out = bench("leaderboard", str(folder), "-g", str(gt_path), "--n-resamples", "30", "--out", str(tmp_path / "lb"),
                cwd=tmp_path)
    assert out.returncode == 3, out.stderr
    assert "Traceback" not in out.stdout + out.stderr
    assert "shifts-bench-long-entry-name" in out.stdout
    listed = out.stdout.split("rejected, not ranked (5 of 7 submissions):\n", 1)[1].splitlines()
    entries = [line for line in listed if not line.startswith("    ")]  # further reasons are indented deeper
    assert [line.split(":", 1)[0].strip() for line in entries] == BAD  # a line each, the entry first
    assert out.stderr.strip() == ("warning: 5 of 7 submissions rejected and not ranked (listed on stdout and in the "
                                  "written files); exit status 3")
    assert "empty.npz" in (tmp_path / "lb" / "leaderboard.csv").read_text()
    assert len(json.loads((tmp_path / "lb" / "leaderboard.json").read_text())["rejected"]) == 5


def test_strict_command_exits_2_and_writes_nothing(mixed, tmp_path):
    gt_path, folder = mixed
    out = bench("leaderboard", str(folder), "-g", str(gt_path), "--n-resamples", "30", "--out", str(tmp_path / "lb"),
                "--strict", cwd=tmp_path)
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.startswith("error: 5 of 7 submissions rejected; nothing ranked (strict)\n")
    assert "  empty.npz: cannot read submission" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "lb").exists()


def test_report_command_lists_the_rejected_on_the_page(mixed, tmp_path):
    gt_path, folder = mixed
    out = bench("report", str(folder), "-g", str(gt_path), "--n-resamples", "30", "--out", str(tmp_path / "rep"),
                cwd=tmp_path)
    assert out.returncode == 3, out.stderr
    assert "(2 entries, 5 rejected)" in out.stdout and "Traceback" not in out.stderr
    page = (tmp_path / "rep" / "index.html").read_text()
    assert page.count('<tr data-rejected="') == 5 and 'id="rejected"' in page


def test_exit_status_is_documented_in_the_help(tmp_path):
    out = bench("leaderboard", "--help", cwd=tmp_path)
    text = " ".join(out.stdout.split())
    assert out.returncode == 0 and "Exit status: 0 when every submission was ranked; 3 when" in text
