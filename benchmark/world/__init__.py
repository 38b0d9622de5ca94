"""The simulated benchmark: SUMO cities, weather, scene cutting, presets and generation.

Importing this package loads nothing heavy; ``ensure_benchmark`` and ``generate`` are imported from
:mod:`benchmark.world.generate` on first use (SUMO itself is needed only when generating).
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["ensure_benchmark", "generate", "default_root"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        # import_module, not "from benchmark.world import generate": that would ask this hook for
        # the attribute "generate" again before the submodule is bound, and recurse
        module = importlib.import_module("benchmark.world.generate")
        return getattr(module, name)
    raise AttributeError(f"module 'benchmark.world' has no attribute {name!r}")
