"""The validated, frozen in-memory forms of a submission and of ground truth.

Both are keyed by request ``(scene_id, track_id)``; row ``i`` of every array belongs to request ``i``.
Objects of these types are built only by the loaders and validators in :mod:`benchmark.formats`,
which check every invariant below once; code downstream trusts them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

HORIZON_STEPS = 25  # T: future steps at 5 Hz, 0.2 s .. 5.0 s
MAX_MODES = 25  # the Shifts scorer's limit on modes per request
STEP_S = 0.2


@dataclass(frozen=True, eq=False)
class Submission:
    """Predictions for N requests with up to K modes each.

    Attributes:
        scene_id: (N,) unicode str array.
        track_id: (N,) int64 array.
        trajectories: (N, K, T, 2) float32, metres in the agent frame; padded modes are zeros.
        weights: (N, K) float32, non-negative, summing to 1 per request over valid modes; padded modes 0.
        uncertainty: (N,) float32, finite; higher means less certain.
        mode_mask: (N, K) bool, True for real modes; requests with fewer than K modes are padded.
        is_ood: (N,) bool or None when the submission does not say.
        metadata: free-form JSON-able description (team, method, description, ...).
        source: where it was read from (a file path), for messages; ``"<arrays>"`` when built in memory.
        weight_normalization: ``None`` when the weights are as submitted, else the opt-in rule that
            produced them from the submitted values (``"sum"`` or ``"softmax"``); results record it.
    """

    scene_id: np.ndarray
    track_id: np.ndarray
    trajectories: np.ndarray
    weights: np.ndarray
    uncertainty: np.ndarray
    mode_mask: np.ndarray
    is_ood: np.ndarray | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict)
    source: str = "<arrays>"
    weight_normalization: str | None = None

    @property
    def n(self) -> int:
        """Number of requests N."""
        return int(self.track_id.shape[0])

    @property
    def num_modes(self) -> int:
        """Padded mode count K."""
        return int(self.trajectories.shape[1])

    @property
    def modes_per_request(self) -> np.ndarray:
        """(N,) int64 number of real modes of each request (K unless ``mode_mask`` pads some)."""
        return self.mode_mask.sum(axis=1, dtype=np.int64)


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """Observed futures of N requests.

    Attributes:
        scene_id: (N,) unicode str array.
        track_id: (N,) int64 array.
        trajectory: (N, T, 2) float64, metres in the agent frame.
        is_ood: (N,) bool, True for requests of the shifted subset.
        tags: optional per-request breakdown columns, each an (N,) array: scene tags as enum-name
            strings (``"track"``, ``"precipitation"``, ``"day_time"``, ``"season"``, ``"sun_phase"``)
            and trajectory tags as bool arrays named by the enum (``"kMoveLeft"``, ...).
        metadata: where it came from (dataset folder, split, ...).
        source: the file it was read from, for messages; ``"<arrays>"`` when built in memory.
    """

    scene_id: np.ndarray
    track_id: np.ndarray
    trajectory: np.ndarray
    is_ood: np.ndarray
    tags: Mapping[str, np.ndarray] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)
    source: str = "<arrays>"

    @property
    def n(self) -> int:
        """Number of requests N."""
        return int(self.track_id.shape[0])
