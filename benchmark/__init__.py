"""Shifts vehicle motion prediction benchmark: the evaluation library (no torch, no simulator).

``from benchmark.evaluate import evaluate`` gives the function that scores a validated submission
(:func:`benchmark.evaluate.evaluate`); ``benchmark.evaluate``, the module, is imported on first use, so
``import benchmark`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any


def __getattr__(name: str) -> Any:
    if name == "evaluate":
        return importlib.import_module("benchmark.evaluate")
    if name == "__version__":  # read on first use: importlib.metadata is slow to import
        from benchmark.provenance import package_version

        return package_version()
    raise AttributeError(f"module 'benchmark' has no attribute {name!r}")
