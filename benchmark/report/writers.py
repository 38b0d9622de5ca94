"""Writers of a leaderboard: CSV, JSON, Markdown, rich tables and the HTML report, all atomic.

Every output treats entry names and metadata as untrusted text: Markdown escapes HTML and Markdown
syntax, CSV neutralises cells a spreadsheet would run as a formula, rich shows names as plain text
(never as console markup), and the HTML page escapes them (see :mod:`benchmark.report.html`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd
from rich.table import Table
from rich.text import Text

from benchmark.io import atomic_write_text
from benchmark.report.columns import COLUMNS, Estimate
from benchmark.report.html import fmt, render_html
from benchmark.report.plots import SUBSET_LABELS
from benchmark.report.text import csv_text, markdown_text
from benchmark.report.published import PUBLISHED_CAVEAT, PUBLISHED_COLUMNS, PUBLISHED_RESULTS, published_text

if TYPE_CHECKING:
    from benchmark.ladder import LadderResult
    from benchmark.leaderboard import Leaderboard

_ARROW = {"lower": "\u2193", "higher": "\u2191"}


def _interval(e: Estimate) -> str:
    return fmt(e.value) if not math.isfinite(e.low) else f"{fmt(e.value)} [{fmt(e.low)}, {fmt(e.high)}]"


def table_frame(board: Leaderboard) -> pd.DataFrame:
    """All three ranked tables as one flat frame: one row per (subset, entry).

    Column names carry the direction, e.g. ``"r_auc_cnll (lower is better)"``, followed by its
    ``ci95_low``/``ci95_high`` columns; the last columns compare the entry with its table's leader.
    """
    names = {e.entry_id: e for e in board.entries}
    records = []
    for subset, table in board.tables.items():
        for row in table.rows:
            entry = names[row.entry_id]
            record: dict[str, object] = {"subset": subset, "rank": row.rank, "entry_id": csv_text(row.entry_id),
                                         "name": csv_text(entry.name), "sha256": entry.sha256}
            for c in COLUMNS:
                cell = row.cells[c.key]
                record[f"{c.key} ({c.direction} is better)"] = cell.value
                record[f"{c.key} ci95_low"], record[f"{c.key} ci95_high"] = cell.low, cell.high
            v = row.versus_leader
            record["gap_to_leader_r_auc_cnll"] = v.difference if v else 0.0
            record["gap ci95_low"], record["gap ci95_high"] = (v.low, v.high) if v else (math.nan, math.nan)
            record["gap p_value"] = v.p_value if v else math.nan
            record["gap significant"] = ("yes" if v.significant else "no") if v else "leader"
            records.append(record)
    return pd.DataFrame.from_records(records)


def render_csv(board: Leaderboard) -> str:
    """The flat table of :func:`table_frame` as CSV text."""
    return table_frame(board).to_csv(index=False, float_format="%.6g")


def render_json(board: Leaderboard) -> str:
    """The whole leaderboard record (``Leaderboard.to_json_dict()``) as JSON text."""
    return json.dumps(board.to_json_dict(), indent=1, allow_nan=False) + "\n"


def render_markdown(board: Leaderboard) -> str:
    """The three ranked tables and the published figures as GitHub-flavoured Markdown."""
    names = {e.entry_id: e.name for e in board.entries}
    lines = ["# Leaderboard", "",
             f"Ranked by R-AUC of cNLL on the full set (lower is better; ties: cNLL, then minADE, then entry id). "
             f"95% scene-bootstrap intervals, {board.config.n_resamples} resamples, seed {board.config.seed}. "
             f"Ground truth sha256 `{board.ground_truth.sha256}`.", ""]
    for subset, table in board.tables.items():
        lines += [f"## {SUBSET_LABELS[subset]} ({table.n_requests} requests)", ""]
        header = ["rank", "entry", f"{COLUMNS[0].label} \u2193", "gap to leader \u2193", "p", "significant"]
        header += [f"{c.label} {_ARROW[c.direction]}" for c in COLUMNS[1:]]
        lines += ["| " + " | ".join(markdown_text(h) for h in header) + " |", "|" + "---|" * len(header)]
        for row in table.rows:
            v = row.versus_leader
            cells = [str(row.rank), markdown_text(names[row.entry_id]), markdown_text(_interval(row.cells[COLUMNS[0].key]))]
            cells += ([markdown_text(_interval(Estimate(v.difference, v.low, v.high))), fmt(v.p_value),
                       "yes" if v.significant else "no"] if v else ["leader", "", ""])
            cells += [markdown_text(_interval(row.cells[c.key])) for c in COLUMNS[1:]]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["## Reported on the real Shifts evaluation set (not comparable)", "", markdown_text(PUBLISHED_CAVEAT), "",
              "| team / method | " + " | ".join(f"{label} \u2193" for _, label in PUBLISHED_COLUMNS) + " | source |",
              "|" + "---|" * (len(PUBLISHED_COLUMNS) + 2)]
    for r in PUBLISHED_RESULTS:
        values = " | ".join(published_text(getattr(r, k)) for k, _ in PUBLISHED_COLUMNS)
        lines.append(f"| {markdown_text(r.name)} | {values} | {markdown_text(r.source)} |")
    return "\n".join(lines) + "\n"


def rich_tables(board: Leaderboard) -> list[Table]:
    """The three ranked tables and the published table as rich tables; names are plain ``Text``."""
    names = {e.entry_id: e.name for e in board.entries}
    tables = []
    for subset, t in board.tables.items():
        table = Table(title=f"{SUBSET_LABELS[subset]} ({t.n_requests} requests)", title_justify="left")
        table.add_column("#", justify="right")
        table.add_column("entry", overflow="fold", max_width=28)
        table.add_column(Text(f"{COLUMNS[0].label} \u2193"), justify="right")
        table.add_column(Text("gap to leader \u2193"), justify="right")
        table.add_column("sig.", justify="center")
        for c in COLUMNS[1:]:
            table.add_column(Text(f"{c.label} {_ARROW[c.direction]}"), justify="right")
        for row in t.rows:
            v = row.versus_leader
            cells = [Text(str(row.rank)), Text(names[row.entry_id]), Text(_interval(row.cells[COLUMNS[0].key]))]
            cells += ([Text(_interval(Estimate(v.difference, v.low, v.high))), Text("yes" if v.significant else "no")]
                      if v else [Text("leader"), Text("")])
            cells += [Text(_interval(row.cells[c.key])) for c in COLUMNS[1:]]
            table.add_row(*cells)
        tables.append(table)
    published = Table(title="Reported on the real Shifts evaluation set: NOT comparable", title_justify="left",
                      caption=PUBLISHED_CAVEAT)
    published.add_column("team / method")
    for _, label in PUBLISHED_COLUMNS:
        published.add_column(Text(f"{label} \u2193"), justify="right")
    for r in PUBLISHED_RESULTS:
        published.add_row(Text(r.name), *(Text(published_text(getattr(r, k))) for k, _ in PUBLISHED_COLUMNS))
    tables.append(published)
    return tables


def _write_all(texts: dict[str, tuple[Path, str]]) -> dict[str, Path]:
    for path, text in texts.values():
        atomic_write_text(path, text)
    return {key: path for key, (path, _) in texts.items()}


def write_tables(board: Leaderboard, out_dir: str | Path) -> dict[str, Path]:
    """``leaderboard.csv``, ``leaderboard.json`` and ``leaderboard.md`` in ``out_dir``.

    All three are rendered in memory first, then each file is replaced atomically.

    Returns:
        ``{"csv": path, "json": path, "md": path}``.
    """
    out = Path(out_dir)
    return _write_all({"csv": (out / "leaderboard.csv", render_csv(board)),
                       "json": (out / "leaderboard.json", render_json(board)),
                       "md": (out / "leaderboard.md", render_markdown(board))})


def write_report(board: Leaderboard, out_dir: str | Path, title: str = "Shifts motion prediction leaderboard",
                 ladder: LadderResult | None = None) -> dict[str, Path]:
    """The HTML page ``index.html`` and the tables of :func:`write_tables` in ``out_dir``.

    With a scored shift-severity ``ladder``, the page gets its section and ``ladder.json`` and
    ``ladder.csv`` are written beside it (see :mod:`benchmark.report.ladder`). Every output (page,
    figures, tables) is rendered in memory before the first file is touched, and every file is replaced
    atomically, so a failure or interruption while rendering leaves the previous report as it was.

    Returns:
        ``{"html": path, "csv": path, "json": path, "md": path}``, and ``"ladder_json"`` and
        ``"ladder_csv"`` with a ladder.
    """
    out = Path(out_dir)
    texts = {"html": (out / "index.html", render_html(board, title, ladder)),
             "csv": (out / "leaderboard.csv", render_csv(board)),
             "json": (out / "leaderboard.json", render_json(board)),
             "md": (out / "leaderboard.md", render_markdown(board))}
    if ladder is not None:
        from benchmark.report.ladder import render_ladder_csv, render_ladder_json

        texts |= {"ladder_json": (out / "ladder.json", render_ladder_json(ladder)),
                  "ladder_csv": (out / "ladder.csv", render_ladder_csv(ladder))}
    return _write_all(texts)
