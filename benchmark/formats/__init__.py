"""Shifts formats: the protobuf schema, submission and ground-truth files (npz and pb)."""

from __future__ import annotations

from benchmark.formats.types import HORIZON_STEPS, MAX_MODES, GroundTruth, Submission

__all__ = ["HORIZON_STEPS", "MAX_MODES", "GroundTruth", "Submission"]
