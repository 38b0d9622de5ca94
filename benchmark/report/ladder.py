"""The shift-severity ladder in a report: a figure per ranked column, entry x level tables, CSV, JSON, HTML.

Figures follow :mod:`benchmark.report.plots` (matplotlib's object API on an Agg canvas, imported only
when a figure or the page is drawn: the tables, CSV and JSON do not need it); the HTML section follows
:mod:`benchmark.report.html` (figures as ``data:`` PNGs). Entry names and the levels' names and
descriptions come from outside the harness: every output escapes them.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from benchmark.errors import BenchmarkError
from benchmark.leaderboard.columns import COLUMNS_BY_KEY, HEADLINE_COLUMNS, Column
from benchmark.leaderboard.ladder import LadderResult
from benchmark.report.html_cells import estimate_cell, header, img
from benchmark.report.text import csv_text, esc
from benchmark.text import clean_text


def _column(key: str) -> Column:
    if key not in {c.key for c in HEADLINE_COLUMNS}:
        raise BenchmarkError(f"ladder column {key!r} is unknown; choose from {[c.key for c in HEADLINE_COLUMNS]}")
    return COLUMNS_BY_KEY[key]


def ladder_table(result: LadderResult, key: str) -> pd.DataFrame:
    """Entry x level table of one column's values.

    Args:
        result: the scored ladder.
        key: one of ``HEADLINE_COLUMNS`` (``"r_auc_cnll"``, ``"cnll"``, ``"min_ade"``, ``"min_fde"``).

    Returns:
        (entries, levels) float frame: index ``entry_id`` in the result's order, columns the level numbers
        in increasing severity; NaN where undefined.
    """
    _column(key)
    levels = [lv.level for lv in result.ladder.levels]
    rows = [[result.score(e.entry_id, level).cells[key].value for level in levels] for e in result.entries]
    return pd.DataFrame(rows, index=pd.Index([e.entry_id for e in result.entries], name="entry_id"),
                        columns=pd.Index(levels, name="level"), dtype=float)


def ladder_frame(result: LadderResult) -> pd.DataFrame:
    """One row per (entry, level): sizes, then each column's value and its ``ci95_low``/``ci95_high``."""
    levels = {lv.level: lv for lv in result.ladder.levels}
    names = {e.entry_id: e.name for e in result.entries}
    records = []
    for s in result.scores:
        record: dict[str, object] = {"entry_id": csv_text(s.entry_id), "name": csv_text(names[s.entry_id]),
                                     "level": s.level, "level_name": csv_text(levels[s.level].name),
                                     "folder": csv_text(levels[s.level].folder), "n_requests": s.n,
                                     "n_scenes": s.n_scenes, "sha256": s.sha256}
        for c in HEADLINE_COLUMNS:
            cell = s.cells[c.key]
            record[f"{c.key} ({c.direction} is better)"] = cell.value
            record[f"{c.key} ci95_low"], record[f"{c.key} ci95_high"] = cell.low, cell.high
        records.append(record)
    return pd.DataFrame.from_records(records)


def render_ladder_csv(result: LadderResult) -> str:
    """The flat table of :func:`ladder_frame` as CSV text."""
    return ladder_frame(result).to_csv(index=False, float_format="%.6g")


def render_ladder_json(result: LadderResult) -> str:
    """The whole ladder record (``LadderResult.to_json_dict()``) as JSON text."""
    return json.dumps(result.to_json_dict(), indent=1, allow_nan=False) + "\n"


def ladder_figure(result: LadderResult, key: str) -> bytes:
    """PNG of one column against severity: one line per entry, error bars of the 95% intervals.

    Entries are drawn side by side around each level (a small horizontal offset) so that their error
    bars do not hide each other; x ticks are the level numbers and names.
    """
    from matplotlib.figure import Figure

    from benchmark.report.plots import _png, plot_label

    column = _column(key)
    levels = result.ladder.levels
    x = np.arange(len(levels), dtype=float)
    width = 0.3 / max(len(result.entries), 1)
    figure = Figure(figsize=(max(6.0, 1.3 * len(levels) + 3.0), 4.0), layout="constrained")
    ax = figure.subplots()
    for i, entry in enumerate(result.entries):
        cells = [result.score(entry.entry_id, lv.level).cells[key] for lv in levels]
        value = np.array([c.value for c in cells])
        low = np.nan_to_num(value - np.array([c.low for c in cells]), nan=0.0)  # no interval: no bar
        high = np.nan_to_num(np.array([c.high for c in cells]) - value, nan=0.0)
        offset = (i - (len(result.entries) - 1) / 2) * width
        ax.errorbar(x + offset, value, yerr=np.stack([low, high]), marker="o", capsize=3,
                    label=plot_label(f"#{i + 1} {entry.name}"))
    ax.set_xticks(x, [plot_label(f"{lv.level}\n{lv.name}", 24) for lv in levels])
    ax.set_xlabel("shift severity level")
    ax.set_ylabel(f"{column.label} ({column.direction} is better)")
    ax.set_title(f"{column.label} by shift severity (95% scene-bootstrap intervals)", fontsize=10)
    ax.grid(alpha=0.3)
    if result.entries:
        ax.legend(fontsize=8, loc="best")
    return _png(figure)


def _levels_table(result: LadderResult) -> str:
    head = (header("level") + header("name", numeric=False) + header("description", numeric=False)
            + header("requests") + header("scenes"))
    rows = "".join(
        f'<tr><td>{lv.level}</td><td class="text">{esc(clean_text(lv.name))}</td>'
        f'<td class="text">{esc(clean_text(lv.description, 1000))}</td><td>{t.n_requests}</td>'
        f'<td>{t.n_scenes}</td></tr>'
        for lv, t in zip(result.ladder.levels, result.truths, strict=True))
    return (f'<table class="sortable" data-table="ladder-levels"><thead><tr>{head}</tr></thead>'
            f'<tbody>{rows}</tbody></table>')


def _entry_level_table(result: LadderResult, key: str) -> str:
    column = COLUMNS_BY_KEY[key]
    head = header("entry", numeric=False) + "".join(
        header(f"{lv.level}: {clean_text(lv.name)}", direction=column.direction) for lv in result.ladder.levels)
    rows = []
    for e in result.entries:
        cells = "".join(estimate_cell(result.score(e.entry_id, lv.level).cells[key]) for lv in result.ladder.levels)
        rows.append(f'<tr data-entry="{esc(e.entry_id)}"><td class="text">{esc(e.name)}</td>{cells}</tr>')
    return (f'<div class="scroll"><table class="sortable" data-table="ladder" data-column="{esc(key)}"><thead><tr>'
            f'{head}</tr></thead><tbody>{"".join(rows)}</tbody></table></div>')


def ladder_section(result: LadderResult) -> str:
    """The "Shift-severity ladder" section of the report page: levels, then a figure and a table per column."""
    first = result.ladder.levels[0]
    parts = [
        '<h2 id="ladder">Shift-severity ladder</h2>',
        f'<p class="note">Every entry scored on {len(result.ladder.levels)} evaluation sets of increasing shift '
        f'severity, each on its own requests (level {first.level} is the least shifted). Entries are ordered as '
        f'the leaderboard orders them on level {first.level}; intervals are 95% scene-bootstrap intervals '
        f'({result.n_resamples} resamples of each level\'s scenes, seed {result.seed}). Every column is lower is '
        f'better; a steeper rise means an entry degrades faster under shift.</p>',
        _levels_table(result),
    ]
    for column in HEADLINE_COLUMNS:
        parts += [f"<h3>{esc(column.label)}</h3>",
                  img(ladder_figure(result, column.key), f"{column.label} by shift severity"),
                  _entry_level_table(result, column.key)]
    return "\n".join(parts)
