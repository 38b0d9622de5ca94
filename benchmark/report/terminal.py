"""The terminal's tables: the ranked leaderboard, one evaluation, and a baseline's scored splits.

Every number goes through :func:`~benchmark.report.display.fmt`, as in every other output, and every
table is a plain rich table (a rule under the header, no frame). Names are participants' text: they are
shown as plain ``rich.text.Text``, never read as console markup. No column folds or cuts its cells
(``no_wrap``): print a table no narrower than its measured width to keep every name and number whole.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

from rich import box
from rich.table import Table
from rich.text import Text

from benchmark.leaderboard.cells import cell, estimate
from benchmark.leaderboard.columns import COLUMNS, HEADLINE_COLUMNS, Column, Estimate
from benchmark.leaderboard.published import PUBLISHED_CAVEAT, PUBLISHED_COLUMNS, PUBLISHED_RESULTS, published_text
from benchmark.report.display import ARROW, SUBSET_LABELS, fmt, interval_text
from benchmark.results import SUBSETS, EvaluationResult
from benchmark.text import clean_text

if TYPE_CHECKING:
    from benchmark.leaderboard import Leaderboard

# plain text tables: a rule under the header, one space between columns, no frame (logs read them best)
_STYLE = {"box": box.SIMPLE_HEAD, "show_edge": False, "pad_edge": False, "collapse_padding": True,
          "title_justify": "left"}


def _stacked(e: Estimate) -> Text:
    """The value over its interval: two lines, so that four columns and a name fit 100 characters."""
    return Text(fmt(e.value) if not math.isfinite(e.low) else f"{fmt(e.value)}\n[{fmt(e.low)}, {fmt(e.high)}]")


def _header(column: Column) -> Text:
    return Text(f"{column.label} {ARROW[column.direction]}")


def rich_tables(board: Leaderboard, wide: bool = False) -> list[Table]:
    """The three ranked tables and the published table as rich tables.

    Args:
        board: the leaderboard.
        wide: every column, the gap to the leader and its significance, each cell on one line (as the CSV
            and Markdown files); otherwise the compact tables: rank, entry and the four columns of
            ``HEADLINE_COLUMNS``, each value over its 95% interval: 67 characters and the longest name.
    """
    names = {e.entry_id: e.name for e in board.entries}
    columns = COLUMNS if wide else HEADLINE_COLUMNS
    show = (lambda e: Text(interval_text(e))) if wide else _stacked
    tables = []
    for subset, t in board.tables.items():
        table = Table(title=f"{SUBSET_LABELS[subset]} ({t.n_requests} requests)", **_STYLE)
        table.add_column("#", justify="right", no_wrap=True)
        table.add_column("entry", no_wrap=True)
        table.add_column(_header(columns[0]), justify="right", no_wrap=True)
        if wide:
            table.add_column(Text(f"gap to leader {ARROW['lower']}"), justify="right", no_wrap=True)
            table.add_column("sig.", justify="center", no_wrap=True)
        for c in columns[1:]:
            table.add_column(_header(c), justify="right", no_wrap=True)
        for row in t.rows:
            v = row.versus_leader
            cells = [Text(str(row.rank)), Text(names[row.entry_id]), show(row.cells[columns[0].key])]
            if wide:
                cells += ([Text(interval_text(Estimate(v.difference, v.low, v.high))),
                           Text("yes" if v.significant else "no")] if v else [Text("leader"), Text("")])
            table.add_row(*cells, *(show(row.cells[c.key]) for c in columns[1:]))
        tables.append(table)
    return [*tables, published_table()]


def published_table() -> Table:
    """The figures published for the real Shifts evaluation set, labelled as not comparable."""
    published = Table(title="Reported on the real Shifts evaluation set: NOT comparable", caption=PUBLISHED_CAVEAT,
                      caption_justify="left", **_STYLE)
    published.add_column("team / method", no_wrap=True)
    for _, label in PUBLISHED_COLUMNS:
        published.add_column(Text(f"{label} {ARROW['lower']}"), justify="right", no_wrap=True)
    for r in PUBLISHED_RESULTS:
        published.add_row(Text(r.name), *(Text(published_text(getattr(r, k))) for k, _ in PUBLISHED_COLUMNS))
    return published


def rejected_lines(board: Leaderboard) -> list[str]:
    """The rejected submissions as plain lines: a heading, then per entry its id and first reason, and
    its further reasons indented; empty when none was rejected. Control characters are replaced."""
    if not board.rejected:
        return []
    total = len(board.entries) + len(board.rejected)
    lines = [f"rejected, not ranked ({len(board.rejected)} of {total} submissions):"]
    for r in board.rejected:
        lines.append(f"  {clean_text(r.entry_id)}: {clean_text(r.reasons[0], 1000)}")
        lines += [f"    {clean_text(x, 1000)}" for x in r.reasons[1:]]
    return lines


def evaluation_table(result: EvaluationResult, wide: bool = False) -> Table:
    """One evaluation by subset (``bench evaluate``).

    Compact: one row per headline column, one column per subset, each value with its 95% interval. Wide:
    one row per metric (the extensions marked so), per subset its mean with interval, R-AUC and F1-AUC.
    """
    subsets = list(result.subsets.values())
    table = Table(**_STYLE)
    table.add_column("metric", no_wrap=True)
    if not wide:
        for subset in subsets:
            table.add_column(f"{SUBSET_LABELS.get(subset.name, subset.name)} (n={subset.n})", justify="right",
                             no_wrap=True)
        for column in HEADLINE_COLUMNS:
            table.add_row(str(_header(column)), *(interval_text(cell(subset, column)) for subset in subsets))
        return table
    table.add_column("better", no_wrap=True)
    for subset in subsets:
        table.add_column(f"{subset.name} (n={subset.n}) mean", justify="right", no_wrap=True)
        table.add_column("R-AUC", justify="right", no_wrap=True)
        table.add_column("F1-AUC", justify="right", no_wrap=True)
    from benchmark.metrics.per_request import EXTENSION_METRICS

    for name in subsets[0].metrics:  # the official ones, then the extensions, marked so
        label = f"{name} (extension)" if name in EXTENSION_METRICS else name
        cells = [label, "lower" if subsets[0].metrics[name].lower_is_better else "higher"]
        for subset in subsets:
            m = subset.metrics[name]
            f_auc = fmt(m.f_auc) if name in result.config.f_metrics else ""
            cells += [interval_text(estimate(m.mean, m.ci95)), fmt(m.r_auc), f_auc]
        table.add_row(*cells)
    return table


def extension_table(result: EvaluationResult) -> Table:
    """Every extension, not in the Shifts scorer (docs/metrics.md): the per-request ones (mean with its
    interval, R-AUC), then the subset figures (Waymo mAP, mode ECE, Spearman of U, OOD PR-AUC: a value)."""
    from benchmark.metrics import EXTENSION_METRICS

    subsets = list(result.subsets.values())
    table = Table(title="extensions (not in the Shifts scorer; docs/metrics.md)", **_STYLE)
    table.add_column("extension", no_wrap=True)
    table.add_column("better", no_wrap=True)
    for subset in subsets:
        table.add_column(f"{subset.name} (n={subset.n})", justify="right", no_wrap=True)
        table.add_column("R-AUC", justify="right", no_wrap=True)
    for name in (m for m in EXTENSION_METRICS if m in subsets[0].metrics):
        cells = [name, "lower" if subsets[0].metrics[name].lower_is_better else "higher"]
        for subset in subsets:
            m = subset.metrics[name]
            cells += [interval_text(estimate(m.mean, m.ci95)), fmt(m.r_auc)]
        table.add_row(*cells)
    for name, figure in subsets[0].set_metrics.items():
        cells = [name, "lower" if figure.lower_is_better else "higher"]
        for subset in subsets:
            value = subset.set_metrics.get(name)
            cells += [fmt(value.value) if value is not None else "", ""]
        table.add_row(*cells)
    return table


def evaluation_caption(result: EvaluationResult, wide: bool = False) -> str:
    """What :func:`evaluation_table`'s numbers are: the interval, the R-AUC, the F1-AUC when shown, the OOD ROC-AUC."""
    config = result.config
    f_auc = (f" F1-AUC: F-beta retention at {config.f_threshold:g} m, beta {config.f_beta:g} (higher is better)."
             if wide else "")
    interval = (f"mean [{config.confidence:.0%} scene-bootstrap interval, {config.n_resamples} resamples, seed "
                f"{config.seed}]" if config.n_resamples else "mean (no intervals: 0 resamples)")
    return (f"{interval}. R-AUC: area under the retention curve by uncertainty (lower is better).{f_auc} "
            f"OOD ROC-AUC of uncertainty: {fmt(result.subsets['full'].ood_roc_auc)}.")


def splits_table(results: Mapping[str, EvaluationResult | None], title: str) -> Table:
    """One row per (split, subset) of a baseline's evaluations: requests and the headline columns' values."""
    table = Table(title=title, **_STYLE)
    for header in ("split", "subset", "requests", *(str(_header(c)) for c in HEADLINE_COLUMNS)):
        table.add_column(header, no_wrap=True, justify="left" if header in ("split", "subset") else "right")
    for split, result in results.items():
        if result is None:
            table.add_row(split, "-", "no ground truth", *([""] * len(HEADLINE_COLUMNS)))
            continue
        for subset in (result.subsets[s] for s in SUBSETS):
            table.add_row(split, SUBSET_LABELS[subset.name], str(subset.n),
                          *(fmt(cell(subset, c).value) for c in HEADLINE_COLUMNS))
    return table
