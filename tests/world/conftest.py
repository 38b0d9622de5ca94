"""Shared fixtures of the world tests: one tiny benchmark generated per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("sumo", reason="the simulated benchmark needs eclipse-sumo")

# tiny_root (one tiny benchmark per test session) lives in tests/conftest.py
