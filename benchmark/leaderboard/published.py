"""Figures published for the real Shifts evaluation set, kept as data with their source.

These numbers were measured on the real Shifts Vehicle Motion Prediction evaluation set (512,652
requests from Moscow, Ann Arbor and Tel Aviv). They are NOT comparable to any number this harness
computes on another set of scenes (the simulated default benchmark, a development split, a subset):
the report prints them in a separate, labelled table and never ranks them with local entries.
"""

from __future__ import annotations

from dataclasses import dataclass

from benchmark.leaderboard.columns import HEADLINE_COLUMNS

PUBLISHED_CAVEAT = (
    "Reported on the real Shifts evaluation set; NOT comparable to the numbers of this benchmark, "
    "which are computed on other scenes."
)

CHALLENGE_SOURCE = "Shifts Challenge 2021, Vehicle Motion Prediction track, final leaderboard"
PAPER_SOURCE = "Shifts paper (Malinin et al., arXiv 2107.07455), RIP-BC baseline table"


@dataclass(frozen=True)
class PublishedResult:
    """One published row; all metrics are on the full real evaluation set, lower is better.

    Attributes:
        name: team or method as published.
        r_auc_cnll: area under the cNLL retention curve.
        cnll: mean corrected negative log-likelihood (summed over the 25 steps, sigma = 1).
        min_ade: mean minADE in metres.
        min_fde: mean minFDE in metres.
        source: where the figures were published.
    """

    name: str
    r_auc_cnll: float
    cnll: float
    min_ade: float
    min_fde: float
    source: str


PUBLISHED_RESULTS: tuple[PublishedResult, ...] = (
    PublishedResult("SBteam", 2.57, 15.67, 0.53, 1.01, CHALLENGE_SOURCE),
    PublishedResult("Alexey & Dmitry", 2.62, 15.59, 0.50, 0.94, CHALLENGE_SOURCE),
    PublishedResult("HOME", 3.45, 24.63, 0.54, 1.07, CHALLENGE_SOURCE),
    PublishedResult("NTU CMLab Mira", 8.63, 61.86, 0.80, 1.72, CHALLENGE_SOURCE),
    PublishedResult("RIP-BC (MA, 5 models) baseline", 10.57, 65.20, 0.824, 1.765, PAPER_SOURCE),
)

# the headline columns: a published row has a figure for each, under the column's key
PUBLISHED_COLUMNS: tuple[tuple[str, str], ...] = tuple((c.key, c.label) for c in HEADLINE_COLUMNS)


def published_text(value: float) -> str:
    """A published figure with the decimals it was published with (at least two): 0.5 -> "0.50"."""
    text = f"{value:.3f}"
    return text[:-1] if text.endswith("0") else text
