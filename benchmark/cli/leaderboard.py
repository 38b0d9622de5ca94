"""Commands of the `leaderboard` room."""

from __future__ import annotations
