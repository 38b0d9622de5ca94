"""Writers of a leaderboard: CSV, JSON, Markdown and the HTML report, all atomic (the terminal's tables are
:mod:`benchmark.report.terminal`'s).

Every output treats entry names and metadata as untrusted text: Markdown escapes HTML and Markdown
syntax, CSV neutralises cells a spreadsheet would run as a formula, and the HTML page escapes them (see
:mod:`benchmark.report.html`).
Rejected submissions are listed with their reasons in every output, and never ranked.

Only the HTML page draws figures: it needs matplotlib (the ``report`` extra), imported when the page is
rendered; the tables, CSV, JSON and Markdown work on a plain install.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from benchmark.io import atomic_write_text
from benchmark.leaderboard.columns import COLUMNS, Estimate
from benchmark.leaderboard.published import PUBLISHED_CAVEAT, PUBLISHED_COLUMNS, PUBLISHED_RESULTS, published_text
from benchmark.optional import require
from benchmark.report.display import ARROW, SUBSET_LABELS, fmt, interval_text
from benchmark.report.text import csv_text, markdown_text
from benchmark.text import clean_text

if TYPE_CHECKING:
    from benchmark.leaderboard import Leaderboard
    from benchmark.leaderboard.ladder import LadderResult


def table_frame(board: Leaderboard) -> pd.DataFrame:
    """All three ranked tables as one flat frame: one row per (subset, entry).

    Column names carry the direction, e.g. ``"r_auc_cnll (lower is better)"``, followed by its
    ``ci95_low``/``ci95_high`` columns; then the columns that compare the entry with its table's leader.
    Each rejected submission follows as one row of subset ``"rejected"``, without rank or figures; the
    last column, ``rejected_reason``, gives its reasons (``"; "`` between them), empty on ranked rows.
    """
    names = {e.entry_id: e for e in board.entries}
    records: list[dict[str, object]] = []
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
            record["rejected_reason"] = ""
            records.append(record)
    for r in board.rejected:
        records.append({"subset": "rejected", "rank": None, "entry_id": csv_text(r.entry_id),
                        "name": csv_text(clean_text(r.path.stem)), "sha256": r.sha256 or "",
                        "rejected_reason": csv_text("; ".join(clean_text(x, 1000) for x in r.reasons))})
    frame = pd.DataFrame.from_records(records)
    return frame.astype({"rank": "Int64"})[list(records[0])] if records else frame


def render_csv(board: Leaderboard) -> str:
    """The flat table of :func:`table_frame` as CSV text."""
    return table_frame(board).to_csv(index=False, float_format="%.6g")


def render_json(board: Leaderboard) -> str:
    """The whole leaderboard record (``Leaderboard.to_json_dict()``) as JSON text."""
    return json.dumps(board.to_json_dict(), indent=1, allow_nan=False) + "\n"


def render_markdown(board: Leaderboard) -> str:
    """The three ranked tables and the published figures as GitHub-flavoured Markdown."""
    names = {e.entry_id: e.name for e in board.entries}
    rejected = (f" {len(board.rejected)} submission(s) rejected, not ranked: see "
                f"[Rejected submissions](#rejected-submissions)." if board.rejected else "")
    lines = ["# Leaderboard", "",
             f"Ranked by R-AUC of cNLL on the full set (lower is better; ties: cNLL, then minADE, then entry id). "
             f"95% scene-bootstrap intervals, {board.config.n_resamples} resamples, seed {board.config.seed}. "
             f"Ground truth sha256 `{board.ground_truth.sha256}`.{rejected}", ""]
    for subset, table in board.tables.items():
        lines += [f"## {SUBSET_LABELS[subset]} ({table.n_requests} requests)", ""]
        header = ["rank", "entry", f"{COLUMNS[0].label} \u2193", "gap to leader \u2193", "p", "significant"]
        header += [f"{c.label} {ARROW[c.direction]}" for c in COLUMNS[1:]]
        lines += ["| " + " | ".join(markdown_text(h) for h in header) + " |", "|" + "---|" * len(header)]
        for row in table.rows:
            v = row.versus_leader
            cells = [str(row.rank), markdown_text(names[row.entry_id]), markdown_text(interval_text(row.cells[COLUMNS[0].key]))]
            cells += ([markdown_text(interval_text(Estimate(v.difference, v.low, v.high))), fmt(v.p_value),
                       "yes" if v.significant else "no"] if v else ["leader", "", ""])
            cells += [markdown_text(interval_text(row.cells[c.key])) for c in COLUMNS[1:]]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if board.rejected:
        lines += ["## Rejected submissions", "", "Not ranked: these files could not be scored.", "",
                  "| entry | sha256 | reasons |", "|---|---|---|"]
        for r in board.rejected:
            reasons = "<br>".join(markdown_text(clean_text(x, 1000)) for x in r.reasons)
            lines.append(f"| {markdown_text(r.entry_id)} | {markdown_text(r.sha256 or 'unreadable')} | {reasons} |")
        lines.append("")
    lines += ["## Reported on the real Shifts evaluation set (not comparable)", "", markdown_text(PUBLISHED_CAVEAT), "",
              "| team / method | " + " | ".join(f"{label} \u2193" for _, label in PUBLISHED_COLUMNS) + " | source |",
              "|" + "---|" * (len(PUBLISHED_COLUMNS) + 2)]
    for r in PUBLISHED_RESULTS:
        values = " | ".join(published_text(getattr(r, k)) for k, _ in PUBLISHED_COLUMNS)
        lines.append(f"| {markdown_text(r.name)} | {values} | {markdown_text(r.source)} |")
    return "\n".join(lines) + "\n"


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

    Raises:
        MissingDependencyError: matplotlib is not installed (nothing is written).

    Returns:
        ``{"html": path, "csv": path, "json": path, "md": path}``, and ``"ladder_json"`` and
        ``"ladder_csv"`` with a ladder.
    """
    require("report", purpose="the HTML report's figures", modules=("matplotlib",))
    from benchmark.report.html import render_html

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
