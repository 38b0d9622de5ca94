"""Exceptions the library raises; only the CLI turns them into messages and exit codes."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field


class BenchmarkError(Exception):
    """Base class of every error the harness raises on purpose (bad input, bad request)."""


@dataclass(frozen=True)
class Problem:
    """One problem found in an input.

    Attributes:
        kind: short machine-readable category, e.g. ``"weight_sum"``; counted per kind in reports.
        message: one human-readable line, naming what was expected and what was found.
        key: the ``(scene_id, track_id)`` request it concerns, when it concerns one.
    """

    kind: str
    message: str
    key: tuple[str, int] | None = None

    def __str__(self) -> str:
        where = f" [scene {self.key[0]!r}, track {self.key[1]}]" if self.key is not None else ""
        return f"{self.kind}: {self.message}{where}"


@dataclass
class InvalidInputError(BenchmarkError):
    """Raised with every problem of an input found in one pass.

    Attributes:
        source: the file (or object description) the problems were found in.
        problems: all problems, in the order found.
        max_listed: how many problems ``str()`` lists before summarising the rest.
    """

    source: str
    problems: list[Problem] = field(default_factory=list)
    max_listed: int = 20

    def __post_init__(self) -> None:
        super().__init__(str(self))

    def counts(self) -> dict[str, int]:
        """Number of problems per kind, in first-seen order."""
        return dict(Counter(p.kind for p in self.problems))

    def __str__(self) -> str:
        counts = ", ".join(f"{k}: {n}" for k, n in self.counts().items())
        lines = [f"{self.source}: {len(self.problems)} problem(s) ({counts})"]
        lines += [f"  {p}" for p in self.problems[: self.max_listed]]
        if len(self.problems) > self.max_listed:
            lines.append(f"  ... and {len(self.problems) - self.max_listed} more")
        return "\n".join(lines)
