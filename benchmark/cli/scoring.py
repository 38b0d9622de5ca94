"""``bench evaluate``, ``bench validate``, ``bench convert``."""

from __future__ import annotations

from benchmark.cli import app  # noqa: F401  (commands are added here)
