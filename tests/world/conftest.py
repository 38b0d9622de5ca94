"""Shared fixtures of the world tests: one tiny benchmark generated per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("sumo", reason="the simulated benchmark needs eclipse-sumo")


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny preset generated once with seed 0 (two workers, as on CI)."""
    from benchmark.world.generate import generate

    return generate("tiny", tmp_path_factory.mktemp("tiny") / "bench", seed=0, workers=2)
