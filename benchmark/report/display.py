"""How numbers and subsets are shown in every output: the figures' decimals and the subsets' labels."""

from __future__ import annotations

import math

from benchmark.results import SUBSETS

SUBSET_LABELS = dict(zip(SUBSETS, ("full set", "in-distribution", "shifted"), strict=True))


def fmt(value: float | None) -> str:
    """A number for display: ``n/a`` when undefined, fewer decimals as magnitude grows."""
    if value is None or not math.isfinite(value):
        return "n/a"
    magnitude = abs(value)
    return f"{value:.1f}" if magnitude >= 100 else f"{value:.2f}" if magnitude >= 10 else f"{value:.3f}"
