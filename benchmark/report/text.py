"""Untrusted text (entry names, file names, metadata) made safe for each output.

Participants choose their team, method, description and file names. Every output passes them through
the function for its medium: :func:`clean_text` first (no control characters: no terminal escape
sequences, no line breaks in a name), then :func:`esc` for HTML, :func:`markdown_text` for Markdown,
:func:`csv_text` for CSV; the terminal shows them as plain ``rich.text.Text`` (never as markup).
"""

from __future__ import annotations

import html
import re
import unicodedata

_CONTROL_CATEGORIES = ("Cc", "Cf", "Zl", "Zp")  # controls, format (bidi overrides), line/paragraph separators
_MARKDOWN_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+\-.!|~>])")
_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def clean_text(text: object, max_length: int = 200, keep: str = "") -> str:
    """``text`` with control characters replaced by U+FFFD and cut to ``max_length`` characters.

    Args:
        text: any value; it is converted with ``str``.
        max_length: longer text is cut and ends in an ellipsis.
        keep: control characters to keep (``"\\n"`` for multi-line descriptions).
    """
    out = "".join("\ufffd" if c not in keep and unicodedata.category(c) in _CONTROL_CATEGORIES else c
                  for c in str(text))
    return out if len(out) <= max_length else out[: max_length - 1] + "\u2026"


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
