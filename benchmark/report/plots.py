"""Report figures as PNG bytes: retention curves, shifted share, error by horizon.

Figures are drawn with matplotlib's object API on an Agg canvas (no pyplot, no global backend
switch). Entry names are participants' text: they are passed through :func:`plot_label`, which
stops matplotlib from reading ``$...$`` as mathtext.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from benchmark.leaderboard.shift import HorizonErrors, RetentionCurves, ShiftedShare
from benchmark.report.display import SUBSET_LABELS

_DPI = 100


def plot_label(text: str, max_length: int = 40) -> str:
    """``text`` shortened and with ``$`` escaped so that matplotlib shows it literally."""
    text = text if len(text) <= max_length else text[: max_length - 1] + "\u2026"
    return text.replace("\\", "\\\\").replace("$", r"\$")


def _png(figure: Figure) -> bytes:
    FigureCanvasAgg(figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=_DPI, metadata={"Software": None})
    return buffer.getvalue()


def retention_figure(curves: Sequence[RetentionCurves], labels: Mapping[str, str], subset: str) -> bytes:
    """One panel per entry: its cNLL retention curve on ``subset`` with the random and optimal curves.

    Args:
        curves: retention curves; those of other subsets are ignored. Panels follow their order.
        labels: entry id -> display label.
        subset: which subset to draw.
    """
    chosen = [c for c in curves if c.subset == subset]
    columns = min(len(chosen), 3) or 1
    rows = math.ceil(len(chosen) / columns) or 1
    figure = Figure(figsize=(4.2 * columns, 3.2 * rows), layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=False)  # own y scale: a good entry is not flattened
    for ax, curve in zip(axes.flat, chosen, strict=False):
        ax.plot(curve.submitted.retained, curve.submitted.value, color="tab:blue", label="submitted uncertainty")
        ax.plot(curve.random.retained, curve.random.value, color="tab:gray", linestyle="--", label="random")
        ax.plot(curve.optimal.retained, curve.optimal.value, color="tab:green", linestyle=":", label="optimal")
        ax.set_title(plot_label(labels[curve.entry_id]), fontsize=9)
        ax.set_xlim(1.0, 0.0)  # read left to right as more requests are rejected
        ax.set_xlabel("fraction of requests retained")
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(chosen):]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel("cNLL (rejected = 0)")
    axes.flat[0].legend(fontsize=8)
    figure.suptitle(f"cNLL retention, {SUBSET_LABELS.get(subset, subset)}", fontsize=11)
    return _png(figure)


def shifted_share_figure(shares: Sequence[ShiftedShare], labels: Mapping[str, str]) -> bytes:
    """Share of shifted requests among those retained, per entry, against the overall share."""
    figure = Figure(figsize=(7.5, 4.0), layout="constrained")
    ax = figure.subplots()
    for share in shares:
        ax.plot(share.curve.retained, share.curve.value, label=plot_label(labels[share.entry_id]))
    if shares:
        ax.axhline(shares[0].overall, color="black", linestyle="--", linewidth=1, label="share in the whole set")
    ax.set_xlim(1.0, 0.0)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("fraction of requests retained (most certain kept)")
    ax.set_ylabel("share of shifted requests retained")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _png(figure)


def horizon_figure(horizons: Sequence[HorizonErrors], labels: Mapping[str, str], metric: str = "min_fde") -> bytes:
    """Mean ``metric`` by prediction horizon: one panel per subset, one line per entry."""
    subsets = [s for s in SUBSET_LABELS if any(h.subset == s and h.metric == metric for h in horizons)]
    figure = Figure(figsize=(4.2 * max(len(subsets), 1), 3.4), layout="constrained")
    axes = figure.subplots(1, max(len(subsets), 1), squeeze=False, sharey=True)[0]
    for ax, subset in zip(axes, subsets, strict=False):
        for h in horizons:
            if h.subset == subset and h.metric == metric:
                ax.plot(h.horizons_s, h.value, marker="o", label=plot_label(labels[h.entry_id]))
        ax.set_title(SUBSET_LABELS[subset], fontsize=10)
        ax.set_xlabel("horizon (s)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"mean {metric.replace('_', ' ')} (m)")
    if subsets:
        axes[0].legend(fontsize=8)
    return _png(figure)


def reliability_figure(diagrams: Sequence[tuple[str, Mapping[str, tuple[float | None, Sequence]]]],
                       labels: Mapping[str, str]) -> bytes:
    """One panel per entry: the reliability diagram of its mode weights, one line per subset.

    Args:
        diagrams: (entry id, subset -> (ECE, bins)) in panel order; ``bins`` are the evaluation's
            (mean confidence, hit frequency, forecasts) per equal-mass bin.
        labels: entry id -> display label.
    """
    columns = min(len(diagrams), 3) or 1
    rows = math.ceil(len(diagrams) / columns) or 1
    figure = Figure(figsize=(4.0 * columns, 3.6 * rows), layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=False)
    for ax, (entry_id, subsets) in zip(axes.flat, diagrams, strict=False):
        ax.plot([0, 1], [0, 1], color="black", linewidth=0.8, linestyle="--", label="calibrated")
        for subset, (ece, bins) in subsets.items():
            if bins:
                ece_text = "n/a" if ece is None else f"{ece:.3f}"
                ax.plot([b[0] for b in bins], [b[1] for b in bins], marker="o", markersize=3,
                        label=f"{SUBSET_LABELS.get(subset, subset)} (ECE {ece_text})")
        ax.set_title(plot_label(labels[entry_id]), fontsize=9)
        ax.set_xlim(0.0, 1.0)
        ax.set_ylim(0.0, 1.0)
        ax.set_xlabel("mode weight (bin mean)")
        ax.set_ylabel("share of modes that were the hit")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    for ax in axes.flat[len(diagrams):]:
        ax.set_visible(False)
    return _png(figure)
