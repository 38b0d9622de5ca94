"""Untrusted text (entry names, file names, metadata) without control characters.

Participants choose their team, method, description and file names. Records keep them cleaned by
:func:`clean_text` (no terminal escape sequences, no line breaks in a name); each output then escapes
them for its medium (:mod:`benchmark.report.text`).
"""

from __future__ import annotations

import unicodedata

_CONTROL_CATEGORIES = ("Cc", "Cf", "Zl", "Zp")  # controls, format (bidi overrides), line/paragraph separators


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
