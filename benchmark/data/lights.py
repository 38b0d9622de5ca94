"""Lane and crosswalk availability from the traffic-light states at one step (raster channels 10, 11).

Lane availability (official rule): 2 unregulated (no section, or the main light is absent,
NOT_WORKING or DISABLED), 1 enabled (GREEN, BLINKING_GREEN, BLINKING_RED), -1 disabled (RED,
RED_YELLOW, YELLOW), -2 unknown (UNKNOWN, INVISIBLE). A lane with a left or right section is ruled
by that additional section instead (UNKNOWN/INVISIBLE -2, DISABLED -1, ENABLED/BLINKING_ENABLED 1),
unless its main light is NOT_WORKING/DISABLED (2). Combinations the official rule leaves open (a
main light ENABLED; an additional light GREEN, RED, ... or absent) draw 0, which is what OpenCV does
with the official code's ``None`` colour.

Crosswalk availability: 2 without control rules; -1 when some rule whose movement is not
MOVEMENT_FORBIDDEN has all its (section, state) pairs among the current light states; else 1.
"""

from __future__ import annotations

import numpy as np

from benchmark.data.arrays import SceneArrays
from benchmark.formats import shifts_pb2

S = shifts_pb2.TrafficLightState
ABSENT = -1  # no light state for the section at this step


def section_states(section_ids: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """State of each section id at one step; ``ABSENT`` where the step has none.

    Args:
        section_ids: (...) int64 section ids.
        lights: (S, 2) int64 (section id, state) pairs of the step; a repeated id keeps its last state.

    Returns:
        (...) int64 ``TrafficLightState`` values or ``ABSENT``.
    """
    if lights.shape[0] == 0:
        return np.full(np.shape(section_ids), ABSENT, dtype=np.int64)
    reversed_ids = lights[::-1, 0]
    ids, first = np.unique(reversed_ids, return_index=True)  # first in reversed = last given
    states = lights[::-1, 1][first]
    pos = np.clip(np.searchsorted(ids, section_ids), 0, ids.shape[0] - 1)
    return np.where(ids[pos] == section_ids, states[pos], ABSENT)


def lane_availability(lane_sections: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """(L,) float64 availability of each lane (values in the module docstring).

    Args:
        lane_sections: (L, 3) int64 section ids (left, main, right); 0 = none.
        lights: (S, 2) int64 (section id, state) pairs at the prediction time.
    """
    left, main, right = lane_sections[:, 0], lane_sections[:, 1], lane_sections[:, 2]
    main_state = section_states(main, lights)
    extra_state = section_states(np.where(left != 0, left, right), lights)
    has_extra = (left != 0) | (right != 0)
    main_only = _lookup(_MAIN_ONLY, main_state)
    with_extra = np.where(np.isin(main_state, (S.STATE_NOT_WORKING, S.STATE_DISABLED)), 2.0,
                          _lookup(_EXTRA, extra_state))
    return np.where(has_extra, with_extra, np.where(main != 0, main_only, 2.0))


def _table(rules: dict[float, tuple[int, ...]]) -> np.ndarray:
    """Availability by ``state + 1`` (index 0 = ``ABSENT``); states no rule names draw 0."""
    table = np.zeros(max(S.values()) + 2)
    for value, states in rules.items():
        table[np.asarray(states) + 1] = value
    return table


def _lookup(table: np.ndarray, state: np.ndarray) -> np.ndarray:
    """``table[state + 1]``, 0 for states beyond the enum (an open proto3 enum may hold any value)."""
    at = state + 1
    known = (at >= 0) & (at < table.shape[0])
    return np.where(known, table[np.where(known, at, 0)], 0.0)


_MAIN_ONLY = _table({2.0: (ABSENT, S.STATE_NOT_WORKING, S.STATE_DISABLED),
                     -1.0: (S.STATE_RED, S.STATE_RED_YELLOW, S.STATE_YELLOW),
                     1.0: (S.STATE_GREEN, S.STATE_BLINKING_GREEN, S.STATE_BLINKING_RED),
                     -2.0: (S.STATE_UNKNOWN, S.STATE_INVISIBLE)})
_EXTRA = _table({-2.0: (S.STATE_UNKNOWN, S.STATE_INVISIBLE), -1.0: (S.STATE_DISABLED,),
                 1.0: (S.STATE_ENABLED, S.STATE_BLINKING_ENABLED)})


def crosswalk_availability(arrays: SceneArrays, lights: np.ndarray) -> np.ndarray:
    """(Cw,) float64 availability of each crosswalk at the step whose lights are ``lights`` (S, 2)."""
    current = {(int(i), int(s)) for i, s in lights}
    out = np.full(len(arrays.crosswalks), 1.0)
    for c in range(len(arrays.crosswalks)):
        rules = arrays.crosswalk_rules.row(c)
        if rules.size == 0:
            out[c] = 2.0
            continue
        for r in rules:
            pairs = arrays.rule_sections.row(int(r))
            if arrays.rule_movement[r] != shifts_pb2.MOVEMENT_FORBIDDEN and all(
                (int(i), int(s)) in current for i, s in pairs
            ):
                out[c] = -1.0
                break
    return out
