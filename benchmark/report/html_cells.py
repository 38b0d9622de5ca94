"""The pieces every table of the HTML report is made of: headers, value cells, sort keys, figures.

Text from a submission reaches them only through :func:`~benchmark.report.text.esc`. No matplotlib
here: the sections that only build tables need none.
"""

from __future__ import annotations

import base64
import math

from benchmark.leaderboard.columns import Estimate
from benchmark.report.display import fmt
from benchmark.report.text import esc


def sort_value(value: float | None) -> str:
    """The ``data-sort`` key of a number: its repr, empty when undefined (sorted last by the page's script)."""
    return "" if value is None or not math.isfinite(value) else repr(float(value))


def img(png: bytes, alt: str) -> str:
    """A figure as an ``<img>`` with a ``data:`` PNG."""
    return f'<img alt="{esc(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}">'


def estimate_cell(estimate: Estimate) -> str:
    """A ``<td>`` of a value over its interval (none when the interval is undefined)."""
    interval = "" if not math.isfinite(estimate.low) else (
        f'<span class="ci">[{fmt(estimate.low)}, {fmt(estimate.high)}]</span>')
    return f'<td data-sort="{sort_value(estimate.value)}">{fmt(estimate.value)}{interval}</td>'


def header(label: str, numeric: bool = True, direction: str | None = None, title: str = "") -> str:
    """A sortable ``<th>``: numbers or text, with the direction in which the column is better."""
    arrow = {"lower": "lower is better", "higher": "higher is better"}.get(direction or "", "")
    kind = "number" if numeric else "text"
    css = "" if numeric else ' class="text"'
    hint = f'<span class="dir">{esc(arrow)}</span>' if arrow else ""
    return f'<th{css} data-type="{kind}" title="{esc(title or arrow)}">{esc(label)}{hint}</th>'
