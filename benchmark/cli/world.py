"""Commands of the `world` room."""

from __future__ import annotations
