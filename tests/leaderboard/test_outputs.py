"""Every output escapes participants' text; writes are atomic; the page makes no network request."""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

import pytest
from rich.console import Console

import benchmark.report.writers as writers
from benchmark.report.html import render_html
from benchmark.leaderboard import LeaderboardConfig, leaderboard
from benchmark.text import clean_text
from benchmark.report.terminal import rich_tables
from benchmark.report.writers import render_csv, render_markdown, write_report

SCRIPT = "<script>alert(1)</script>"
FILE_NAME = "<b onmouseover=alert(5)>x.npz"  # a file name cannot hold "/"
HOSTILE = {
    "team": SCRIPT,
    "method": '"><img src=x onerror=alert(2)>',
    "description": "[link](javascript:alert(3)) | =HYPERLINK(\"x\") $\\alpha$ [bold red]markup[/]",
    "extra": {"nested": "</style><script>alert(4)</script>"},
}


@pytest.fixture
def board(benchmark_files, tmp_path):
    gt_path, folder = benchmark_files({
        FILE_NAME: (0.2, HOSTILE),
        "=cmd|calc.npz": (1.0, {"team": "\x1b[31mred\x1b[0m team\nsecond line"}),
    })
    return leaderboard([folder], ground_truth=gt_path, config=LeaderboardConfig(n_resamples=50), cache_dir=None)


def test_html_shows_hostile_text_as_text(board):
    page = render_html(board)
    scripts = re.findall(r"<script\b[^>]*>", page)
    assert scripts == ["<script>"]  # the page's own sorting script only
    assert "<img src=x" not in page and "</style><script>" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "&quot;&gt;&lt;img src=x onerror=alert(2)&gt;" in page
    assert "&lt;b onmouseover=alert(5)&gt;x.npz" in page and "<b " not in page
    assert "\x1b" not in page


def test_html_loads_nothing_from_anywhere(board):
    page = render_html(board)
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:)""", page)
    assert "url(" not in page and "@import" not in page
    csp = re.search(r'http-equiv="Content-Security-Policy" content="([^"]+)"', page).group(1)
    assert "default-src 'none'" in csp and "img-src data:" in csp


def test_markdown_escapes_html_and_table_syntax(board):
    text = render_markdown(board)
    assert "<script>" not in text and "&lt;script&gt;" in text
    tables, current = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            current.append(len(re.findall(r"(?<!\\)\|", line)))
        elif current:
            tables.append(current)
            current = []
    assert len(tables) == 4
    for pipes in tables:  # a pipe in a name would add a column to its row
        assert len(set(pipes)) == 1, pipes


def test_csv_neutralises_formulas_and_parses_back(board):
    rows = list(csv.DictReader(io.StringIO(render_csv(board))))
    assert len(rows) == 3 * len(board.entries)
    assert {r["entry_id"] for r in rows} == {FILE_NAME, "'=cmd|calc.npz"}
    assert "r_auc_cnll (lower is better)" in rows[0] and "ood_roc_auc (higher is better)" in rows[0]


def test_terminal_shows_markup_and_escapes_as_plain_text(board):
    console = Console(file=io.StringIO(), width=400, color_system=None)
    for table in rich_tables(board):
        console.print(table)
    out = console.file.getvalue()
    assert SCRIPT in out and "\x1b" not in out
    assert "\ufffd[31mred" in out  # control characters replaced, never sent to the terminal


def test_clean_text_replaces_controls_and_cuts():
    assert clean_text("a\nb\x1b[0m\u202ec") == "a\ufffdb\ufffd[0m\ufffdc"
    assert clean_text("x" * 300, max_length=10) == "x" * 9 + "\u2026"
    assert clean_text("line\nnext\x07", keep="\n") == "line\nnext\ufffd"


def test_report_files_and_json_record(board, tmp_path):
    paths = write_report(board, tmp_path / "report")
    assert sorted(p.name for p in paths.values()) == ["index.html", "leaderboard.csv", "leaderboard.json",
                                                      "leaderboard.md"]
    record = json.loads(paths["json"].read_text())
    assert record["schema_version"] == 1 and record["ground_truth"]["sha256"] == board.ground_truth.sha256
    assert record["entries"][0]["metadata"]["team"] == SCRIPT  # the record keeps the raw text
    assert "NOT comparable" in record["published"]["caveat"]
    assert [r["name"] for r in record["published"]["rows"]][0] == "SBteam"
    assert not list((tmp_path / "report").glob(".*tmp*"))


def test_interrupted_render_leaves_the_old_report(board, tmp_path, monkeypatch):
    out = tmp_path / "report"
    write_report(board, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken(*args, **kwargs):
        raise KeyboardInterrupt  # e.g. Ctrl-C while the figures are drawn

    monkeypatch.setattr(writers, "render_markdown", broken)
    with pytest.raises(KeyboardInterrupt):
        write_report(board, out, title="a new title")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_interrupted_file_write_leaves_the_old_file(board, tmp_path, monkeypatch):
    out = tmp_path / "report"
    write_report(board, out)
    old = (out / "index.html").read_bytes()
    real_write_text = Path.write_text

    def half_then_fail(self, text, *args, **kwargs):
        real_write_text(self, text[: len(text) // 2], *args, **kwargs)
        raise OSError("disk full")

    monkeypatch.setattr(Path, "write_text", half_then_fail)
    with pytest.raises(OSError, match="disk full"):
        write_report(board, out, title="other")
    monkeypatch.undo()
    assert (out / "index.html").read_bytes() == old
    assert sorted(p.name for p in out.iterdir()) == ["index.html", "leaderboard.csv", "leaderboard.json",
                                                     "leaderboard.md"]
