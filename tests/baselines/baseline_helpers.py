"""Helpers of the baseline tests: tiny synthetic splits and shrunken configs."""

from __future__ import annotations

import dataclasses

from synthetic_requests import SyntheticRequests

RASTER = 64  # pixels per side in tests; presets use 128


def small(config, raster_size: int = RASTER):
    """A learned baseline's config with a smaller raster (ViT positions follow the raster size)."""
    model = config.model
    if hasattr(model, "raster_size"):
        model = dataclasses.replace(model, raster_size=raster_size)
    return dataclasses.replace(config, model=model)


def split(n: int, name: str, ood_fraction: float = 0.5, raster_size: int = RASTER) -> SyntheticRequests:
    """``n`` synthetic requests whose scene ids start with ``name``."""
    return SyntheticRequests(n, seed=1, raster_size=raster_size, ood_fraction=ood_fraction, scene_prefix=name)
