"""Fixtures shared by several rooms' tests."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny simulated benchmark generated once with seed 0 (two workers, as on CI). Do not modify it."""
    pytest.importorskip("sumo", reason="the simulated benchmark needs eclipse-sumo")
    from benchmark.world.generate import generate

    return generate("tiny", tmp_path_factory.mktemp("tiny") / "bench", seed=0, workers=2)
