"""Commands of the `baselines` room."""

from __future__ import annotations
