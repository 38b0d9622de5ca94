"""Untrusted text (entry names, file names, metadata) made safe for each output.

Participants choose their team, method, description and file names. Every output passes them through
the function for its medium: :func:`benchmark.text.clean_text` first (no control characters: no terminal
escape sequences, no line breaks in a name), then :func:`esc` for HTML, :func:`markdown_text` for
Markdown, :func:`csv_text` for CSV; the terminal shows them as plain ``rich.text.Text`` (never as markup).
"""

from __future__ import annotations

import html
import re

_MARKDOWN_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+\-.!|~>])")
_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def esc(value: object) -> str:
    """``value`` as text safe in HTML element content and in single- or double-quoted attributes."""
    return html.escape(str(value), quote=True)


def markdown_text(text: object) -> str:
    """``text`` safe in a Markdown table cell: HTML escaped, Markdown syntax and pipes backslashed."""
    return _MARKDOWN_SPECIAL.sub(r"\\\1", html.escape(str(text), quote=True))


def csv_text(text: object) -> str:
    """``text`` safe in a CSV cell opened by a spreadsheet: a leading formula character is quoted."""
    text = str(text)
    return "'" + text if text.startswith(_FORMULA_START) else text
