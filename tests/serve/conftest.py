"""Fixtures of the server's tests (the helpers are in conftest_serve.py)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest_serve import challenge, server  # noqa: E402,F401  (fixtures)
