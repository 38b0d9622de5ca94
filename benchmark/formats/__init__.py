"""Shifts formats: the protobuf schema, submission and ground-truth files (npz and pb), the checker.

Public API: :func:`load_submission`, :func:`save_submission`, :func:`load_ground_truth`,
:func:`save_ground_truth`, :func:`validate_submission` (returns a :class:`ValidationReport`) and
:func:`convert`. The file formats are documented in :mod:`benchmark.formats.files` (submissions) and
:mod:`benchmark.formats.ground_truth`; what a reader accepts before reading (caps on sizes and
counts) in :mod:`benchmark.formats.limits`.
"""

from __future__ import annotations

from benchmark.formats.files import (
    ConversionReport,
    convert,
    load_ground_truth,
    load_submission,
    save_ground_truth,
    save_submission,
    submission_arrays,
)
from benchmark.formats.ground_truth import ground_truth_from_arrays
from benchmark.formats.raw import UnreadableFileError
from benchmark.formats.types import HORIZON_STEPS, MAX_MODES, GroundTruth, Submission
from benchmark.formats.validate import ValidationReport, validate_submission

__all__ = [
    "HORIZON_STEPS",
    "MAX_MODES",
    "ConversionReport",
    "GroundTruth",
    "Submission",
    "UnreadableFileError",
    "ValidationReport",
    "convert",
    "ground_truth_from_arrays",
    "load_ground_truth",
    "load_submission",
    "save_ground_truth",
    "save_submission",
    "submission_arrays",
    "validate_submission",
]
