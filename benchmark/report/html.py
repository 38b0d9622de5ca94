"""The self-contained HTML report: one static page, no network requests.

CSS and the sorting script are inlined, figures are base64 PNG ``data:`` URIs, and a Content
Security Policy allows nothing else (no fetches, no external resources; only the page's own script
and style, pinned by their sha256). Every string that came from a submission goes through
:func:`esc` (``html.escape`` with quotes), which makes it safe both as element text and inside a
quoted attribute; no submission text is ever placed inside the script.
"""

from __future__ import annotations

import base64
import hashlib
import json
from collections.abc import Mapping
from importlib import resources
from string import Template
from typing import TYPE_CHECKING, Any

from benchmark.leaderboard.columns import COLUMNS, COLUMNS_BY_KEY, Estimate
from benchmark.leaderboard.published import PUBLISHED_CAVEAT, PUBLISHED_COLUMNS, PUBLISHED_RESULTS, published_text
from benchmark.report.display import SUBSET_LABELS, fmt
from benchmark.report.html_cells import estimate_cell, header, img, sort_value
from benchmark.report.ladder import ladder_section
from benchmark.report.plots import horizon_figure, reliability_figure, retention_figure, shifted_share_figure
from benchmark.report.text import esc
from benchmark.text import clean_text

if TYPE_CHECKING:
    from benchmark.leaderboard import Leaderboard, SubsetTable
    from benchmark.leaderboard.ladder import LadderResult


def _template(name: str) -> str:
    return resources.files("benchmark.report").joinpath("templates", name).read_text(encoding="utf-8")


def _digest(text: str) -> str:
    return "sha256-" + base64.b64encode(hashlib.sha256(text.encode("utf-8")).digest()).decode("ascii")


def _ranked_table(board: Leaderboard, table: SubsetTable) -> str:
    names = {e.entry_id: e.name for e in board.entries}
    overall = {row.entry_id: row.rank for row in board.tables["full"].rows}
    head = [header("rank"), header("overall rank"), header("entry", numeric=False)]
    head += [header(COLUMNS[0].label, direction=COLUMNS[0].direction),
             header("gap to leader", direction="lower", title="R-AUC cNLL of the entry minus the leader's, "
                     "with its 95% paired scene-bootstrap interval"),
             header("p-value"), header("significant", numeric=False)]
    head += [header(c.label, direction=c.direction) for c in COLUMNS[1:]]
    body = []
    for row in table.rows:
        cells = [f'<td data-sort="{row.rank}">{row.rank}</td>',
                 f'<td data-sort="{overall[row.entry_id]}">{overall[row.entry_id]}</td>',
                 f'<td class="text" data-sort="{esc(names[row.entry_id])}">{esc(names[row.entry_id])}</td>']
        cells.append(estimate_cell(row.cells[COLUMNS[0].key]))
        v = row.versus_leader
        if v is None:
            cells += ['<td data-sort="0">leader</td>', '<td data-sort="">&ndash;</td>',
                      '<td class="text" data-sort="">&ndash;</td>']
        else:
            cells += [estimate_cell(Estimate(v.difference, v.low, v.high)),
                      f'<td data-sort="{sort_value(v.p_value)}">{fmt(v.p_value)}</td>',
                      f'<td class="text {"yes" if v.significant else "no"}">{"yes" if v.significant else "no"}</td>']
        cells += [estimate_cell(row.cells[c.key]) for c in COLUMNS[1:]]
        body.append(f'<tr data-entry="{esc(row.entry_id)}">{"".join(cells)}</tr>')
    return (f'<h3>{esc(SUBSET_LABELS[table.subset])} <span class="note">({table.n_requests} requests, '
            f'{table.n_scenes} scenes)</span></h3>\n<div class="scroll"><table class="sortable" data-subset="{esc(table.subset)}">'
            f'<thead><tr>{"".join(head)}</tr></thead><tbody>{"".join(body)}</tbody></table></div>')


def _published_table() -> str:
    head = header("team / method", numeric=False) + "".join(header(label, direction="lower")
                                                            for _, label in PUBLISHED_COLUMNS)
    head += header("source", numeric=False)
    rows = []
    for r in PUBLISHED_RESULTS:
        values = "".join(f'<td data-sort="{getattr(r, k)}">{published_text(getattr(r, k))}</td>'
                         for k, _ in PUBLISHED_COLUMNS)
        rows.append(f'<tr><td class="text">{esc(r.name)}</td>{values}<td class="text">{esc(r.source)}</td></tr>')
    return (f'<h2 id="published">Reported on the real Shifts evaluation set</h2><p class="caveat">'
            f'{esc(PUBLISHED_CAVEAT)}</p><table class="sortable" data-table="published"><thead><tr>{head}'
            f'</tr></thead><tbody>{"".join(rows)}</tbody></table>')


def _gap_table(board: Leaderboard) -> str:
    keys = [c.key for c in COLUMNS if c.subset_only is None]
    head = header("entry", numeric=False) + "".join(
        header(f"{COLUMNS_BY_KEY[k].label}: in / shifted / \u0394", direction=COLUMNS_BY_KEY[k].direction)
        for k in keys)
    gaps = {(g.entry_id, g.column): g for g in board.shift.gaps}
    rows = []
    for entry in board.entries:
        cells = "".join(
            f'<td data-sort="{sort_value(gaps[entry.entry_id, k].difference)}">{fmt(gaps[entry.entry_id, k].in_distribution)}'
            f' / {fmt(gaps[entry.entry_id, k].shifted)}<span class="ci">\u0394 {fmt(gaps[entry.entry_id, k].difference)}'
            f'</span></td>' for k in keys)
        rows.append(f'<tr><td class="text">{esc(entry.name)}</td>{cells}</tr>')
    return (f'<div class="scroll"><table class="sortable" data-table="gaps"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(rows)}</tbody></table></div>')


def _tag_tables(board: Leaderboard) -> str:
    names = {e.entry_id: e.name for e in board.entries}
    parts = []
    for t in board.shift.tags:
        head = header(t.tag, numeric=False) + header("requests") + header("shifted")
        head += "".join(header(names[e.entry_id], direction="lower") for e in board.entries)
        rows = []
        for i, value in enumerate(t.values):
            cells = "".join(
                f'<td data-sort="{sort_value(t.cells[e.entry_id][i])}">{fmt(t.cells[e.entry_id][i])}</td>'
                if t.cells[e.entry_id][i] is not None else '<td class="hidden-cell" data-sort="">hidden</td>'
                for e in board.entries)
            rows.append(f'<tr><td class="text">{esc(value)}</td><td>{t.counts[i]}</td>'
                        f'<td>{t.shifted_counts[i]}</td>{cells}</tr>')
        parts.append(f'<h3>{esc(t.tag)}: mean {esc(t.metric)}</h3><div class="scroll"><table class="sortable" '
                     f'data-table="tag"><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table></div>')
    if not parts:
        return '<p class="note">The ground truth carries no tags.</p>'
    minimum = board.config.min_tag_count
    return f'<p class="note">Cells of rows with fewer than {minimum} requests are hidden.</p>' + "".join(parts)


def _rejected_section(board: Leaderboard) -> str:
    """The rejected submissions, each with its reasons (untrusted: escaped); empty when none was rejected."""
    if not board.rejected:
        return ""
    head = header("entry", numeric=False) + header("sha256", numeric=False) + header("reasons", numeric=False)
    rows = "".join(
        f'<tr data-rejected="{esc(r.entry_id)}"><td class="text">{esc(clean_text(r.entry_id))}</td>'
        f'<td class="text"><code>{esc(r.sha256 or "unreadable")}</code></td><td class="text">'
        + "<br>".join(esc(clean_text(x, 1000)) for x in r.reasons) + "</td></tr>"
        for r in board.rejected)
    return (f'<h2 id="rejected">Rejected submissions</h2><p class="caveat">{len(board.rejected)} submission(s) '
            f'could not be scored and are not ranked.</p><table class="sortable" data-table="rejected"><thead><tr>'
            f'{head}</tr></thead><tbody>{rows}</tbody></table>')


def _metadata_list(items: Mapping[str, Any]) -> str:
    rows = []
    for key, value in items.items():
        text = value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)
        rows.append(f"<dt>{esc(clean_text(key))}</dt><dd>{esc(clean_text(text, 4000, keep=chr(10)))}</dd>")
    return f'<dl class="meta">{"".join(rows)}</dl>'


def _entries(board: Leaderboard) -> str:
    parts = []
    for rank, e in enumerate(board.entries, start=1):
        fixed = {"file": e.path.name, "sha256": e.sha256, "requests": e.result.subsets["full"].n}
        parts.append(f'<div class="entry" data-entry="{esc(e.entry_id)}"><h3>#{rank} {esc(e.name)}</h3>'
                     f'{_metadata_list(fixed)}{_metadata_list(dict(e.metadata))}</div>')
    return "".join(parts)


def _figures(board: Leaderboard, labels: Mapping[str, str]) -> tuple[str, str]:
    retention = "".join(img(retention_figure(board.shift.retention, labels, s), f"cNLL retention, {s}")
                        for s in SUBSET_LABELS if any(c.subset == s for c in board.shift.retention))
    share = img(shifted_share_figure(board.shift.shifted_share, labels), "share of shifted requests retained")
    horizons = (img(horizon_figure(board.shift.horizons, labels), "minFDE by horizon")
                if any(h.metric == "min_fde" for h in board.shift.horizons)
                else '<p class="note">No per-horizon columns in the evaluation.</p>')
    return retention + share, horizons


# (figure, label) of the calibration table, all read from each entry's evaluation
_CALIBRATION = (("mode_ece", "mode ECE", "lower"), ("mode_brier", "mode Brier", "lower"),
                ("spearman_u_cnll", "Spearman U, cNLL", "higher"), ("spearman_u_min_ade", "Spearman U, minADE", "higher"))


def _calibration_section(board: Leaderboard, labels: Mapping[str, str]) -> str:
    """Reliability diagrams of the mode weights and a table of ECE, Brier and Spearman of U, by subset."""
    diagrams = []
    head = header("entry", numeric=False) + header("subset", numeric=False)
    head += "".join(header(label, direction=direction) for _, label, direction in _CALIBRATION)
    rows = []
    for entry in board.entries:
        subsets = {}
        for name, subset in entry.result.subsets.items():
            ece = subset.set_metrics.get("mode_ece")
            if ece is None or not ece.bins:
                continue
            subsets[name] = (ece.value, ece.bins)
            values = [subset.metrics["mode_brier"].mean if key == "mode_brier" else subset.set_metrics[key].value
                      for key, _, _ in _CALIBRATION]
            rows.append(f'<tr><td class="text">{esc(entry.name)}</td><td class="text">{esc(SUBSET_LABELS[name])}</td>'
                        + "".join(f'<td data-sort="{sort_value(v)}">{fmt(v)}</td>' for v in values) + "</tr>")
        if subsets:
            diagrams.append((entry.entry_id, subsets))
    if not diagrams:
        return '<p class="note">The evaluations hold no calibration figures.</p>'
    return (f'{img(reliability_figure(diagrams, labels), "reliability of the mode weights")}<div class="scroll">'
            f'<table class="sortable" data-table="calibration"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(rows)}</tbody></table></div>')


def _footer(board: Leaderboard) -> str:
    config = json.dumps(board.to_json_dict()["config"], indent=2, sort_keys=True)
    gt = board.ground_truth
    return (f'<footer><p>shifts-bench {esc(board.provenance.get("package_version"))}, git commit '
            f'<code>{esc(board.provenance.get("git_commit") or "unknown")}</code>, report schema '
            f'{board.schema_version}. Ground truth <code>{esc(gt.path)}</code>, sha256 '
            f'<code data-gt-sha256="{esc(gt.sha256)}">{esc(gt.sha256)}</code>, {gt.n_requests} requests '
            f'({gt.n_shifted} shifted).</p><p>Configuration:</p><pre>{esc(config)}</pre></footer>')


def render_html(board: Leaderboard, title: str = "Shifts motion prediction leaderboard",
                ladder: LadderResult | None = None) -> str:
    """The whole report page for ``board`` as one string, with the shift-severity ``ladder`` section when given."""
    labels = {e.entry_id: f"#{i} {e.name}" for i, e in enumerate(board.entries, start=1)}
    curves, horizons = _figures(board, labels)
    cfg = board.config
    body = "\n".join([
        f"<h1>{esc(title)}</h1>",
        f'<p class="lead">{len(board.entries)} entries scored on {board.ground_truth.n_requests} requests '
        f'({board.ground_truth.n_shifted} shifted). Ranked by R-AUC of cNLL on the full set, lower is better; '
        f'ties go to the lower cNLL, then the lower minADE, then the entry id. Intervals are 95% scene-bootstrap '
        f'intervals ({cfg.n_resamples} resamples, seed {cfg.seed}); "significant" is a paired scene bootstrap of '
        f'the R-AUC cNLL gap to the table\'s leader at p &lt; {cfg.alpha}. Click a column header to sort.'
        + (f' {len(board.rejected)} submission(s) rejected and not ranked: see Rejected submissions below.'
           if board.rejected else "") + '</p>',
        '<h2 id="ranking">Ranking</h2>',
        *(_ranked_table(board, board.tables[s]) for s in ("full", "in_distribution", "shifted")),
        _rejected_section(board),
        _published_table(),
        '<h2 id="shift">Shift analysis</h2><h3>In-distribution vs shifted</h3>',
        _gap_table(board),
        "<h3>Retention curves and shifted share</h3>",
        '<p class="note">Rejecting the most uncertain requests first (their error counted as 0); random and '
        "optimal rejection for reference. The last figure shows the share of shifted requests among those "
        "retained: a useful uncertainty rejects shifted requests first.</p>",
        curves,
        '<h2 id="horizons">Error by horizon</h2>', horizons,
        '<h2 id="calibration">Calibration</h2><p class="note">Extensions, not in the Shifts scorer. Each '
        "request's hit is its mode of least ADE; a mode's weight is read as the probability that it is the "
        "hit. The diagrams bin the weights of all modes into 15 bins of equal count (ties kept together): a "
        "calibrated model lies on the diagonal. ECE is the count-weighted mean gap to it; mode Brier is the "
        "mean over requests of sum_k (w_k - [k is the hit])^2. Spearman: rank correlation of U with each "
        'request\'s error (higher: U orders errors better).</p>', _calibration_section(board, labels),
        *([] if ladder is None else [ladder_section(ladder)]),
        '<h2 id="tags">By tag</h2>', _tag_tables(board),
        '<h2 id="entries">Entries</h2>', _entries(board),
        _footer(board),
    ])
    css, js = _template("report.css").strip("\n"), _template("sort.js")
    # the template wraps the style in one newline on each side; the hash covers exactly that text
    csp = (f"default-src 'none'; img-src data:; style-src '{_digest(chr(10) + css + chr(10))}'; "
           f"script-src '{_digest(js)}'; base-uri 'none'; form-action 'none'")
    return Template(_template("report.html")).substitute(csp=csp, title=esc(title), css=css, js=js, body=body)
