"""R-AUC, F-beta AUC and OOD ROC-AUC of requests repeated by integer multiplicities, many vectors at once.

A scene-bootstrap resample repeats request i ``c_i`` times (``c_i``: how often its scene was drawn). The
statistics here score such resamples exactly, without building the repeated arrays, for a batch of B
count vectors at a time, in O(N) per vector.

Order. Positions j = 0 .. N - 1 sort U descending, equal U in input order (``argsort(-U, kind="stable")``).
Read backwards this is the official F-beta retention order (ascending U, among equal U the later request
first); R-AUC and ROC-AUC group ties, so the order among equal U does not matter to them. With c_j the
copies at position j, ``P_j = c_0 + ... + c_j`` (the copies at least as uncertain as j, j included),
``P_{-1} = 0`` and ``M = P_{N-1}``, all exact integers. Sums over "entries" s are over the count table
(scenes), with c_s the count of entry s.

- R-AUC (:mod:`benchmark.metrics.retention`): the copies of j have average ascending rank
  ``M - P_j + (c_j + 1) / 2``, so ``M (M + 1) R-AUC = sum_j e_j c_j (M + 1 - rank_j)``
  ``= sum_j e_j c_j P_j - 1/2 sum_s (c_s^2 - c_s) E_s`` (E_s: the errors of entry s summed). The first sum
  has only non-negative terms, so nothing cancels. In a tie group at positions a .. b every copy has the
  group's average rank: ``e_j c_j (P_{a-1} + P_b + 1) / 2`` replaces ``e_j c_j (2 P_j - c_j + 1) / 2``.
- ROC-AUC of U for is_ood (weighted Mann-Whitney, :mod:`benchmark.metrics.ood`): with Q shifted copies,
  D = M - Q others and Q_j the shifted copies up to j, the shifted copies at j outrank the
  ``(M - P_j) - (Q - Q_j)`` other copies after j; summing (``sum_shifted c_j Q_j = (Q^2 + sum c_j^2) / 2``),
  ``W = D Q + (Q^2 + sum_s c_s^2 q_s) / 2 - sum_{j shifted} c_j P_j`` (q_s: shifted requests of entry s),
  and ROC-AUC = W / (Q D); every term is an integer below 2**53, so W is exact. A tie group with Q_g
  shifted and D_g other copies counts each of their pairs 1/2: W gains ``Q_g D_g / 2`` minus the
  number of its pairs with the shifted copy first.
- F-beta AUC in the official order: with r copies retained, ``F_r = (1 + b^2) TP_r / (b^2 T + r)``
  (T acceptable copies in all, K = b^2 T) and the area is ``(sum_{r=1..M} F_r - F_M / 2) / (M + 1)``,
  as :func:`benchmark.leaderboard.intervals.f_auc_interval` states. The c_j copies of j follow
  ``R_j = M - P_j`` retained copies of which A_j acceptable; with ``x_j = K + R_j``, a_j = 1 for an
  acceptable request and H the harmonic numbers, their terms sum to
  ``sum_{k=1..c_j} (A_j + a_j k) / (x_j + k) = a_j c_j + (A_j - a_j x_j) (H(x_j + c_j) - H(x_j))``.
  Since ``x_j + c_j = x_{j-1}``, summing by parts leaves, with ``G(n) = n H(n)``,
  ``sum_r TP_r / (K + r) = T + T H(K + M) - sum_runs (G(K + M - P_{s-1}) - G(K + M - P_e))``
  over the maximal runs s .. e of consecutive acceptable positions. For an integer b^2 every argument
  of G is an integer: G is tabulated from a cumulative sum in extended precision and kept as two
  float64 parts (hi + lo), so differences of nearby entries keep full precision.

Layout: positions are cut into blocks of ``span = rows * lanes`` consecutive positions, small enough for
the cache; within a block, position j (counted from the block's first) sits at row ``j % rows``, lane
``j // rows`` of a (rows, lanes) grid with the B count vectors innermost, so that a block's prefix sums
are ``rows`` vectorised adds. A block is scored completely (counts gathered, prefix sums, R-AUC
products, P read at the few positions that the runs and tie groups need) before the next one. The count
vectors of a batch share each pass over a block, so a batch is as wide as the arrays of the probed
positions (``probes x B``) allow.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from benchmark.metrics._blas import add_product
from benchmark.metrics._checks import MetricInputError, as_finite_vector
from benchmark.metrics._ties import Ties, tie_positions, tie_r_auc, tie_sides, tie_wins
from benchmark.metrics._workspace import Workspace
from benchmark.metrics.harmonic import NTimesHarmonic, f_auc_of_runs

_BLOCK_CELLS = 1 << 18  # positions x count vectors of one block: 1 MiB per int32 array, in cache
_ROWS = 16  # rows of a block's grid: its prefix sums take this many vectorised adds
_BATCH_CELLS = 1 << 22  # probed positions x count vectors that :func:`batch_size` aims at
_MAX_BATCH = 32  # wider batches gain little: the count table outgrows the cache


@dataclass(frozen=True, eq=False)
class CountsLayout:
    """N requests sorted by U in cache-sized blocks, ready to score batches of multiplicity vectors.

    Build with :func:`counts_layout`; score with :func:`score_counts`.

    Attributes:
        n: number of requests N.
        table_size: entries of the count table (scenes for a scene bootstrap, N for per-request counts).
        batch: how many count vectors to score at once (:func:`batch_size` of the probed positions); the
            block grid is planned for it, any other number works too.
        order: (N,) descending stable argsort of U (position j holds request ``order[j]``).
        rows, lanes: grid of one block (module docstring); a block holds ``rows * lanes`` positions.
        cell_entry: (blocks, rows, lanes) intp count-table entry of each cell (``table_size`` for the
            padding after position N - 1, whose count is 0).
        n_errors: m, the error arrays whose R-AUC is computed.
        cell_weights: (m + s, blocks, rows * lanes) float64 per cell: the m error arrays, then (s = 1, with
            ROC-AUC) 1 for a shifted request; 0 in padding.
        entry_weights: (m + s, table_size) float64 the same summed per count-table entry.
        probe_cells: (p,) intp cell within its block of each position whose P is read (runs, ties).
        probe_bounds: (blocks + 1,) block k's probes are ``probe_cells[probe_bounds[k]:probe_bounds[k + 1]]``.
        accepted_runs: (2, r) probes of the position before each run of acceptable positions (p, standing
            for P_{-1} = 0, before position 0) and of its last position; None without F-beta AUC.
        beta2: b^2 of the F-beta AUC, an integer.
        ties: tie groups of U, or None when all U differ.
        harmonic: the table of ``G(n) = n H(n)`` (grown on demand), or None without F-beta AUC.
    """

    n: int
    table_size: int
    batch: int
    order: np.ndarray
    rows: int
    lanes: int
    cell_entry: np.ndarray
    n_errors: int
    cell_weights: np.ndarray
    entry_weights: np.ndarray
    probe_cells: np.ndarray
    probe_bounds: np.ndarray
    accepted_runs: np.ndarray | None
    beta2: int
    ties: Ties | None
    harmonic: NTimesHarmonic | None

    @property
    def roc(self) -> bool:
        """Whether the ROC-AUC of U for is_ood is computed."""
        return self.cell_weights.shape[0] > self.n_errors


@dataclass(frozen=True, eq=False)
class CountScores:
    """Statistics of a batch of B multiplicity vectors (NaN where a statistic is undefined).

    Attributes:
        r_auc: (m, B) R-AUC of each error array of the layout; NaN where every count is 0.
        roc_auc: (B,) ROC-AUC of U for is_ood, or None; NaN where a class has no copy.
        f_auc: (B,) F-beta AUC, or None; NaN where no copy is acceptable.
    """

    r_auc: np.ndarray
    roc_auc: np.ndarray | None
    f_auc: np.ndarray | None


def descending_order(uncertainty: np.ndarray) -> np.ndarray:
    """(N,) intp: U descending, equal U in input order; reversed, the official F-beta retention order."""
    return np.argsort(-np.asarray(uncertainty, dtype=np.float64), kind="stable")


def batch_size(probes: int) -> int:
    """How many count vectors to score at once when P is read at ``probes`` positions (tie groups and runs
    of acceptable requests): at most 32, and ``probes x B`` about 2**22 at most, which bounds the arrays
    of the tie and F-beta corrections (several ``probes x B`` int64 and complex128 arrays per batch)."""
    return int(min(_MAX_BATCH, max(1, _BATCH_CELLS // max(probes, 1))))


def counts_layout(
    uncertainty: np.ndarray,
    table_index: np.ndarray,
    table_size: int,
    *,
    errors: Sequence[np.ndarray] = (),
    is_ood: np.ndarray | None = None,
    f_errors: np.ndarray | None = None,
    f_threshold: float = 1.0,
    f_beta: float = 1.0,
) -> CountsLayout:
    """Sorts U once and arranges what :func:`score_counts` needs.

    Args:
        uncertainty: (N,) finite U, higher = less certain.
        table_index: (N,) int in [0, table_size): the count-table entry of each request (its scene).
        table_size: number of count-table entries.
        errors: (N,) finite error arrays whose R-AUC is wanted.
        is_ood: (N,) bool, True for shifted requests: the ROC-AUC of U for it is wanted.
        f_errors: (N,) finite errors whose F-beta AUC is wanted (acceptable: ``f_errors <= f_threshold``).
        f_threshold: F-beta's acceptable error.
        f_beta: F-beta's beta; ``f_beta ** 2`` must be an integer (1 for F1).

    Raises:
        MetricInputError: lengths differ, a value is not finite, or ``f_beta ** 2`` is not an integer.
    """
    u = as_finite_vector(uncertainty, "uncertainty")
    n = u.shape[0]
    index = np.asarray(table_index, dtype=np.intp).reshape(-1)
    if index.shape[0] != n:
        raise MetricInputError(f"table_index must have length N = {n}; got {index.shape[0]}")
    beta2 = float(f_beta) ** 2
    if f_errors is not None and beta2 != round(beta2):
        raise MetricInputError(f"f_beta ** 2 must be an integer for the multiplicity F-beta AUC; got {beta2!r}")
    order = descending_order(u)
    weights, shifted = _weight_arrays(errors, is_ood, n)
    n_errors = len(weights) - (is_ood is not None)
    before_runs = last_runs = np.zeros(0, dtype=np.intp)
    if f_errors is not None:
        before_runs, last_runs = _accepted_runs(as_finite_vector(f_errors, "f_errors", n) <= f_threshold, order)
    tied, tie_group = tie_positions(u[order])
    positions = np.unique(np.concatenate([tied, before_runs[before_runs >= 0], last_runs]))
    batch = batch_size(positions.shape[0])
    rows = max(1, min(_ROWS, n))
    lanes = max(1, min(_BLOCK_CELLS // (rows * batch), -(-n // rows)))
    span = rows * lanes
    blocks = max(1, -(-n // span))
    local = positions % span
    ties = _ties(positions, tied, tie_group, order, index, weights[:n_errors], shifted) if tied.size else None
    grid = _Grid(order, blocks, rows, lanes)
    return CountsLayout(
        n=n,
        table_size=int(table_size),
        batch=batch,
        order=order,
        rows=rows,
        lanes=lanes,
        cell_entry=grid.cells(index, int(table_size)),
        n_errors=n_errors,
        cell_weights=np.array([grid.cells(w, 0.0) for w in weights]).reshape(len(weights), blocks, span),
        entry_weights=np.array([np.bincount(index, weights=w, minlength=table_size) for w in weights]).reshape(
            len(weights), int(table_size)),
        probe_cells=(local % rows) * lanes + local // rows,
        probe_bounds=np.searchsorted(positions, np.arange(blocks + 1) * span),
        accepted_runs=np.stack([_probe(positions, before_runs), _probe(positions, last_runs)])
        if f_errors is not None else None,
        beta2=int(round(beta2)),
        ties=ties,
        harmonic=NTimesHarmonic((1 + int(round(beta2))) * n + 2) if f_errors is not None else None,
    )


@dataclass(frozen=True)
class _Grid:
    """Input order -> the (blocks, rows, lanes) cells of the layout (module docstring, "Layout")."""

    order: np.ndarray
    blocks: int
    rows: int
    lanes: int

    def cells(self, values: np.ndarray, fill: float | int) -> np.ndarray:
        """(blocks, rows, lanes) ``values`` in position order, ``fill`` in the padding after position N - 1."""
        n, span = self.order.shape[0], self.rows * self.lanes
        padded = np.concatenate([values[self.order], np.full(self.blocks * span - n, fill, dtype=values.dtype)])
        return np.ascontiguousarray(padded.reshape(self.blocks, self.lanes, self.rows).transpose(0, 2, 1))


def _weight_arrays(errors: Sequence[np.ndarray], is_ood: np.ndarray | None, n: int) -> tuple[list[np.ndarray], np.ndarray]:
    """The cell weights (the error arrays, then 1.0 for a shifted request when ``is_ood`` is given) and
    the (N,) bool shifted flags (all False without ``is_ood``)."""
    weights = [as_finite_vector(e, f"errors[{k}]", n) for k, e in enumerate(errors)]
    shifted = np.zeros(n, dtype=bool)
    if is_ood is not None:
        shifted = np.asarray(is_ood, dtype=bool).reshape(-1)
        if shifted.shape[0] != n:
            raise MetricInputError(f"is_ood must have length N = {n}; got {shifted.shape[0]}")
        weights.append(shifted.astype(np.float64))
    return weights, shifted


def _accepted_runs(acceptable: np.ndarray, order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The maximal runs s .. e of consecutive acceptable positions: (s - 1) and e of each, as positions."""
    accepted = acceptable[order]
    edges = np.diff(np.concatenate([[0], accepted.astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1) - 1, np.flatnonzero(edges == -1) - 1


def _probe(positions: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Position -> its probe (index into the sorted ``positions`` whose P is read); position -1 -> the
    extra probe standing for P_{-1} = 0."""
    return np.where(at >= 0, np.searchsorted(positions, at), positions.shape[0])


def _ties(positions: np.ndarray, tied: np.ndarray, tie_group: np.ndarray, order: np.ndarray, index: np.ndarray,
          errors: list[np.ndarray], shifted: np.ndarray) -> Ties:
    """The tie groups of U at the ``tied`` positions (runs ``tie_group``), with what their corrections need."""
    first = np.flatnonzero(np.diff(np.concatenate([[-1], tie_group])) != 0)
    last = np.append(first[1:], tied.size) - 1
    tied_errors = np.array([e[order][tied] for e in errors])
    return Ties(
        probe=_probe(positions, tied), entry=index[order][tied], group=tie_group, group_first=first,
        end=_probe(positions, tied[last]), errors=tied_errors.reshape(len(errors), tied.size),
        shifted=shifted[order][tied].astype(np.int64),
    )


@dataclass(frozen=True, eq=False)
class _Batch:
    """A batch of B count vectors prepared once for every layout scored on it."""

    table: np.ndarray  # (table_size + 1, B) int counts by entry, the last row 0 (padding)
    as_float: np.ndarray  # (B, table_size) float64 counts
    pairs: np.ndarray  # (B, table_size) float64 c_s^2 - c_s


def score_counts(layout: CountsLayout, counts: np.ndarray, workspace: Workspace | None = None) -> CountScores:
    """Every statistic of ``layout`` for each multiplicity vector (module docstring for the formulas).

    Args:
        layout: from :func:`counts_layout`.
        counts: (B, table_size) non-negative integer counts, one row per vector (e.g. a resample); one
            (table_size,) vector is accepted too. Request i is repeated ``counts[table_index[i]]`` times.
        workspace: scratch memory to reuse across calls (one per thread); a fresh one when None.

    Returns:
        :class:`CountScores`: (m, B) and (B,) arrays; (m,) and 0-d arrays for a single vector.
    """
    counts = np.asarray(counts)
    scores = score_many([layout], counts.reshape(-1, layout.table_size), workspace)[0]
    if counts.ndim == 1:
        return CountScores(scores.r_auc[:, 0], None if scores.roc_auc is None else scores.roc_auc[0],
                           None if scores.f_auc is None else scores.f_auc[0])
    return scores


def score_many(layouts: Sequence[CountsLayout], counts: np.ndarray,
               workspace: Workspace | None = None) -> list[CountScores]:
    """:func:`score_counts` of several layouts over the same count table (e.g. one per submission scored
    on the same requests), the counts prepared once; each result equals that layout's own.

    Args:
        layouts: layouts with the same ``table_size``.
        counts: (B, table_size) non-negative integer counts.
        workspace: scratch memory to reuse across calls (one per thread); a fresh one when None.
    """
    ws = Workspace() if workspace is None else workspace
    widest = int(counts.max()) if counts.size else 0
    # int32 holds every prefix count (M <= widest N) and the products of score and f_auc_of_runs
    small = all((widest * lay.n + 1) * (widest + 2 + lay.beta2) < 2**31 for lay in layouts)
    table = ws.array("table", (counts.shape[1] + 1, counts.shape[0]), np.int32 if small else np.int64)
    table[:-1] = counts.T
    table[-1] = 0  # the padding cells' count
    as_float = ws.array("counts", counts.shape, np.float64)
    np.copyto(as_float, counts)
    pairs = np.multiply(as_float, as_float, out=ws.array("pairs", counts.shape, np.float64))
    pairs -= as_float
    batch = _Batch(table, as_float, pairs)
    return [_score(layout, batch, ws) for layout in layouts]


def _score(layout: CountsLayout, batch: _Batch, ws: Workspace) -> CountScores:
    b = batch.as_float.shape[0]
    probe_p, copies, dots = _walk(layout, batch.table, ws)
    m_f = copies.astype(np.float64)
    pair_sums = np.array([np.einsum("bg,g->b", batch.pairs, w) for w in layout.entry_weights]).reshape(-1, b)
    sides = tie_sides(layout.ties, batch.table, probe_p) if layout.ties is not None else None
    n_err = layout.n_errors
    with np.errstate(invalid="ignore", divide="ignore"):
        numerator = dots[:n_err] - 0.5 * pair_sums[:n_err]
        if sides is not None:
            numerator += tie_r_auc(layout.ties, *sides)
        r_auc = numerator / (m_f * (m_f + 1.0))
        r_auc[:, copies == 0] = np.nan
        roc = f_auc = None
        if layout.roc:
            q = np.einsum("bg,g->b", batch.as_float, layout.entry_weights[n_err])
            d = m_f - q
            wins = d * q + 0.5 * (q * q + pair_sums[n_err] + q) - dots[n_err]
            if sides is not None:
                wins += tie_wins(layout.ties, *sides)
            roc = np.where((q > 0) & (d > 0), wins / (q * d), np.nan)
        if layout.accepted_runs is not None:
            before, last = layout.accepted_runs
            f_auc = f_auc_of_runs(layout.harmonic, layout.beta2, probe_p, before, last, copies, ws)
    return CountScores(r_auc, roc, f_auc)


def _walk(layout: CountsLayout, table: np.ndarray, ws: Workspace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Walks the blocks: (p + 1, B) P at the probes (the last row P_{-1} = 0), (B,) M, and the (m + s, B)
    ``sum_j w_j c_j P_j`` of each cell weight w."""
    b, dtype = table.shape[1], table.dtype
    rows, lanes = layout.rows, layout.lanes
    c = ws.array("c", (rows, lanes, b), dtype)
    prefix = ws.array("prefix", (rows, lanes, b), dtype)
    c_flat, p_flat = c.reshape(-1, b), prefix.reshape(-1, b)
    n_weights = layout.cell_weights.shape[0]
    product = ws.array("product", c_flat.shape, dtype) if n_weights else None
    as_float = ws.array("as_float", c_flat.shape, np.float64) if n_weights else None
    probe_p = ws.array("probe_p", (layout.probe_cells.shape[0] + 1, b), dtype)
    probe_p[-1] = 0
    totals = ws.array("totals", (lanes, b), dtype)
    offsets = ws.array("offsets", (lanes, b), dtype)
    dots = np.zeros((n_weights, b))
    before = np.zeros(b, dtype=dtype)  # copies in the blocks before
    for k in range(layout.cell_entry.shape[0]):
        np.take(table, layout.cell_entry[k], axis=0, out=c, mode="clip")
        np.sum(c, axis=0, dtype=dtype, out=totals)  # (lanes, B) copies in each lane of the block
        np.cumsum(totals, axis=0, dtype=dtype, out=offsets)
        offsets -= totals
        offsets += before  # copies before each lane
        np.add(offsets, c[0], out=prefix[0])
        for r in range(1, rows):
            np.add(prefix[r - 1], c[r], out=prefix[r])
        np.copyto(before, prefix[rows - 1, lanes - 1])
        if n_weights:
            np.multiply(c_flat, p_flat, out=product)  # c_j P_j, exact
            as_float[...] = product
            for w in range(n_weights):  # one product per weight: each row's rounding its own
                add_product(layout.cell_weights[w:w + 1, k], as_float, dots[w:w + 1])  # sum_j w_j c_j P_j
        lo, hi = layout.probe_bounds[k], layout.probe_bounds[k + 1]
        if hi > lo:
            np.take(p_flat, layout.probe_cells[lo:hi], axis=0, out=probe_p[lo:hi], mode="clip")
    return probe_p, before.astype(np.int64), dots
