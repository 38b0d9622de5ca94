"""Shifts vehicle motion prediction benchmark: the evaluation library (no torch, no simulator)."""

from __future__ import annotations

from benchmark.provenance import package_version

__version__ = package_version()
