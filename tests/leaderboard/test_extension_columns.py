"""The extension columns (Waymo, calibration, energy score, OOD PR-AUC) in the full tables and the report's
calibration section; the compact table and the ranking do not move."""

from __future__ import annotations

import csv
import io
import math

import pytest
from rich.console import Console

from benchmark.leaderboard import LeaderboardConfig, leaderboard
from benchmark.leaderboard.columns import COLUMNS_BY_KEY, HEADLINE_COLUMNS, RANK_ORDER
from benchmark.report.html import render_html
from benchmark.report.text import markdown_text
from benchmark.report.terminal import rich_tables
from benchmark.report.writers import render_csv, render_markdown

NEW = ("waymo_miss_rate_5s", "waymo_map_5s", "waymo_soft_map_5s", "energy_score", "mode_brier", "mode_ece",
       "spearman_u_cnll", "ood_pr_auc")


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    from benchmark.formats import save_ground_truth, save_submission
    from lb_constructed import make_ground_truth, noisy_submission

    folder = tmp_path_factory.mktemp("extension-columns")
    gt = make_ground_truth()
    save_ground_truth(gt, folder / "gt.npz")
    (folder / "subs").mkdir()
    for i, noise in enumerate((0.3, 1.5)):
        save_submission(noisy_submission(gt, noise, seed=7 + i, metadata={"team": f"t{i}"}), folder / "subs" / f"{i}.npz")
    return leaderboard([folder / "subs"], ground_truth=folder / "gt.npz", config=LeaderboardConfig(n_resamples=30),
                       cache_dir=None)


def test_the_new_columns_hold_the_evaluations_figures(board):
    rows = list(csv.DictReader(io.StringIO(render_csv(board))))
    by_entry = {e.entry_id: e.result for e in board.entries}
    for row in rows:
        result = by_entry[row["entry_id"]].subsets[row["subset"]]
        for key in NEW:
            column = COLUMNS_BY_KEY[key]
            cell = row[f"{key} ({column.direction} is better)"]
            if column.statistic == "mean":
                want = result.metrics[column.metric].mean
            elif column.subset_only not in (None, row["subset"]):
                want = None
            else:
                want = result.set_metrics[column.metric].value
            if want is None:
                assert cell in ("", "nan"), (key, cell)
            else:
                assert float(cell) == pytest.approx(want, rel=1e-5), key
    full = [r for r in rows if r["subset"] == "full"]
    assert all(math.isfinite(float(r["ood_pr_auc (higher is better)"])) for r in full)
    markdown = render_markdown(board)
    assert all(markdown_text(COLUMNS_BY_KEY[key].label) in markdown for key in NEW)


def test_compact_table_and_ranking_keys_are_unchanged(board):
    assert [c.key for c in HEADLINE_COLUMNS] == ["r_auc_cnll", "cnll", "min_ade", "min_fde"]
    assert RANK_ORDER == ("r_auc_cnll", "cnll", "min_ade")
    console = Console(width=100, record=True)
    for table in rich_tables(board):
        console.print(table)
    assert "Waymo" not in console.export_text()
    console = Console(width=400, record=True)
    for table in rich_tables(board, wide=True):
        console.print(table)
    assert "Waymo soft mAP 5 s" in console.export_text()


def test_report_has_a_calibration_section_with_a_diagram_and_each_entrys_ece(board):
    page = render_html(board)
    section = page[page.index('<h2 id="calibration">'):page.index('<h2 id="tags">')]
    assert section.count("<img ") == 1 and 'alt="reliability of the mode weights"' in section
    for entry in board.entries:
        ece = entry.result.subsets["full"].set_metrics["mode_ece"].value
        assert f"{ece:.3f}" in section
