"""How numbers and subsets are shown in every output: the one number format, the subsets' labels, the arrows."""

from __future__ import annotations

import math

from benchmark.leaderboard.columns import Estimate
from benchmark.results import SUBSETS

SUBSET_LABELS = dict(zip(SUBSETS, ("full set", "in-distribution", "shifted"), strict=True))
ARROW = {"lower": "\u2193", "higher": "\u2191"}  # the direction in which a column is better


def fmt(value: float | None) -> str:
    """A number for display: ``n/a`` when undefined, fewer decimals as magnitude grows."""
    if value is None or not math.isfinite(value):
        return "n/a"
    magnitude = abs(value)
    return f"{value:.1f}" if magnitude >= 100 else f"{value:.2f}" if magnitude >= 10 else f"{value:.3f}"


def interval_text(e: Estimate) -> str:
    """``value [low, high]``, or the value alone when it has no interval."""
    return fmt(e.value) if not math.isfinite(e.low) else f"{fmt(e.value)} [{fmt(e.low)}, {fmt(e.high)}]"
