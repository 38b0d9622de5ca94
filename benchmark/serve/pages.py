"""The server's HTML: Jinja2 templates (autoescaped: team names, file names, metadata and reasons are
untrusted text) over the leaderboard's own tables, with the report's number format."""

from __future__ import annotations

import base64
from functools import cache
from pathlib import Path
from typing import Any

from benchmark.leaderboard import Leaderboard
from benchmark.leaderboard.cells import subset_cells
from benchmark.leaderboard.columns import COLUMNS
from benchmark.report.display import ARROW, SUBSET_LABELS, fmt, interval_text
from benchmark.results import EvaluationResult
from benchmark.serve.config import Phase

TEMPLATES = Path(__file__).with_name("templates")


@cache
def environment() -> Any:
    """The Jinja2 environment of :data:`TEMPLATES`, escaping every value."""
    import jinja2

    return jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), autoescape=True,
                              undefined=jinja2.StrictUndefined)


def render(template: str, **values: Any) -> str:
    """One page, its values escaped."""
    return environment().get_template(template).render(**values)


def _columns() -> list[dict[str, str]]:
    return [{"key": c.key, "label": f"{c.label} {ARROW[c.direction]}"} for c in COLUMNS]


def board_tables(board: Leaderboard | None) -> list[dict[str, Any]]:
    """Each ranked table as rows of display text: rank, entry, every column's value [95% interval], and the
    paired comparison with the table's leader (gap [interval], p-value, significant at the config's alpha)."""
    if board is None:
        return []
    names = {e.entry_id: e.name for e in board.entries}
    tables = []
    for subset, table in board.tables.items():
        rows = []
        for row in table.rows:
            v = row.versus_leader
            versus = ("leader" if v is None else
                      f"+{fmt(v.difference)} [{fmt(v.low)}, {fmt(v.high)}], p={fmt(v.p_value)}"
                      + (" (significant)" if v.significant else " (not significant)"))
            rows.append({"rank": row.rank, "entry_id": row.entry_id, "name": names[row.entry_id],
                         "cells": [interval_text(row.cells[c.key]) for c in COLUMNS],
                         "sort": [row.cells[c.key].value for c in COLUMNS], "versus": versus})
        tables.append({"subset": subset, "label": SUBSET_LABELS[subset], "n_requests": table.n_requests,
                       "n_scenes": table.n_scenes, "rows": rows})
    return tables


def board_page(board: Leaderboard | None, title: str, phase: Phase, links: list[tuple[str, str]]) -> str:
    """A phase's board: the ranked tables of the entry each team shows, and links to every phase's board."""
    return render("board.html", title=title, columns=_columns(), tables=board_tables(board),
                  alpha=None if board is None else board.config.alpha, phase=phase,
                  links=links if len(links) > 1 else [])


def result_tables(result: EvaluationResult | None) -> list[dict[str, Any]]:
    """Every column's value [95% interval] on each subset of one evaluation (the owner's page)."""
    if result is None:
        return []
    return [{"label": SUBSET_LABELS[name], "n": subset.n,
             "cells": [(c.label, interval_text(e)) for c, e in zip(COLUMNS, subset_cells(subset).values(),
                                                                    strict=True)]}
            for name, subset in result.subsets.items()]


def retention_plots(result: EvaluationResult, curve_points: int) -> list[dict[str, str]]:
    """The cNLL retention curve of one evaluation on each subset with requests, drawn by the report's
    :func:`~benchmark.report.plots.retention_figure` as a PNG ``data:`` URL (the page loads nothing)."""
    from benchmark.leaderboard import ScoredEntry
    from benchmark.leaderboard.shift import retention_curves
    from benchmark.report.plots import retention_figure

    entry = ScoredEntry("submission", "this submission", Path("submission"), "", {}, result)
    plots = []
    for name, subset in result.subsets.items():
        if subset.n:
            png = retention_figure([retention_curves(entry, name, curve_points)], {"submission": "this submission"},
                                   name)
            plots.append({"label": SUBSET_LABELS[name], "src": "data:image/png;base64,"
                          + base64.b64encode(png).decode("ascii")})
    return plots
