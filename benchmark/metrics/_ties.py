"""Tie groups of U in :mod:`benchmark.metrics.multiplicity`: the corrections of R-AUC and ROC-AUC.

Positions are those of the multiplicity layout (U descending); a tie group is a maximal run of two or
more positions of exactly equal U. For each count vector, c and P (the copies at each position, and up
to and including it) at the tied positions give what grouping the ties adds (formulas in
:mod:`benchmark.metrics.multiplicity`); all of it is exact integer arithmetic until the final products.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Ties:
    """Positions in groups of two or more equal U, in position order, with their groups."""

    probe: np.ndarray  # (t,) probe of each tied position
    entry: np.ndarray  # (t,) its count-table entry
    group: np.ndarray  # (t,) its group, 0 .. g - 1
    group_first: np.ndarray  # (g,) index into ``probe`` of each group's first position
    end: np.ndarray  # (g,) probe of each group's last position
    errors: np.ndarray  # (m, t) errors of the tied positions
    shifted: np.ndarray  # (t,) int64, 1 for a shifted request


def tie_positions(u_sorted: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions in runs of two or more equal U, and the run (0, 1, ...) of each."""
    same = u_sorted[1:] == u_sorted[:-1]  # position j + 1 continues the run of equal U of position j
    if not same.any():
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    tied = np.zeros(u_sorted.shape[0], dtype=bool)
    tied[1:] |= same
    tied[:-1] |= same
    positions = np.flatnonzero(tied)
    starts = np.ones(positions.shape[0], dtype=bool)
    starts[1:] = ~same[positions[1:] - 1]  # a tied position not equal to its predecessor starts a run
    return positions, np.cumsum(starts) - 1


def tie_sides(ties: Ties, table: np.ndarray, probe_p: np.ndarray) -> tuple[np.ndarray, ...]:
    """(t, B) int64 c and P of the tied positions; (g, B) P at each group's end and copies before it."""
    c_t = np.take(table, ties.entry, axis=0).astype(np.int64)
    p_t = np.take(probe_p, ties.probe, axis=0).astype(np.int64)
    end = np.take(probe_p, ties.end, axis=0).astype(np.int64)
    before = p_t[ties.group_first] - c_t[ties.group_first]
    return c_t, p_t, end, before


def tie_r_auc(ties: Ties, c_t: np.ndarray, p_t: np.ndarray, end: np.ndarray, before: np.ndarray) -> np.ndarray:
    """(m, B) what the tie groups add to the R-AUC numerators."""
    weight = (c_t * ((before + end)[ties.group] - 2 * p_t + c_t)).astype(np.float64)  # 2 (tied - untied) / e
    terms = np.array([np.einsum("tb,t->b", weight, e) for e in ties.errors])
    return 0.5 * terms.reshape(len(ties.errors), c_t.shape[1])


def tie_wins(ties: Ties, c_t: np.ndarray, p_t: np.ndarray, end: np.ndarray, before: np.ndarray) -> np.ndarray:
    """(B,) what the tie groups add to the Mann-Whitney count W: Q_g D_g / 2 - #{shifted copy first}."""
    q_t = c_t * ties.shifted[:, None]  # shifted copies at each tied position
    q_g = np.add.reduceat(q_t, ties.group_first, axis=0)
    squares_g = np.add.reduceat(q_t * c_t, ties.group_first, axis=0)
    others_g = (end - before) - q_g
    twice = (q_g * others_g - 2 * end * q_g + q_g * q_g - squares_g).sum(axis=0) + 2 * (q_t * p_t).sum(axis=0)
    return 0.5 * twice.astype(np.float64)
