"""Shifts vehicle motion prediction benchmark: the evaluation library (no torch, no simulator).

``benchmark.evaluate(submission, ground_truth, ...)`` scores a validated submission (see
:mod:`benchmark.evaluate`); it is imported on first use, so ``import benchmark`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

from benchmark.provenance import package_version

__version__ = package_version()


def __getattr__(name: str) -> Any:
    if name == "evaluate":
        return importlib.import_module("benchmark.evaluate")  # a module that can be called as evaluate()
    raise AttributeError(f"module 'benchmark' has no attribute {name!r}")
