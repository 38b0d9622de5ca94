"""What every baseline produces: a :class:`Prediction` per batch, from a :class:`Predictor` (no torch here)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True, eq=False)
class Prediction:
    """Predictions for a batch of B requests, in the agent frame.

    Attributes:
        trajectories: (B, K, T, 2) float32, metres; T = 25 steps at 5 Hz.
        weights: (B, K) float32, non-negative, summing to 1 per request.
        uncertainty: (B,) float32, one scalar per request; higher means less certain.
    """

    trajectories: np.ndarray
    weights: np.ndarray
    uncertainty: np.ndarray


class Predictor(Protocol):
    """Anything that turns a collated batch of the request item contract into a :class:`Prediction`."""

    def predict(self, batch: Mapping[str, Any]) -> Prediction: ...
