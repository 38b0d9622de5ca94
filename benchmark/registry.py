"""A small name -> entry registry with lazy imports and "did you mean" answers."""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Iterator
from typing import Generic, TypeVar

from benchmark.errors import BenchmarkError

T = TypeVar("T")


class UnknownNameError(BenchmarkError, KeyError):
    """An unknown registry name; the message lists the closest names and all names."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class Registry(Generic[T]):
    """Register entries by name; entries may be given as ``"module:attribute"`` strings.

    A string entry is imported only when its name is asked for, so listing a registry never
    imports heavy modules (torch models). Registering a name twice raises, naming both entries.

    Args:
        kind: what the entries are, used in messages ("baseline").
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._entries: dict[str, T | str] = {}

    def register(self, name: str, entry: T | str) -> None:
        """Register ``entry`` (an object, or a ``"module:attribute"`` string) under ``name``."""
        if name in self._entries:
            raise BenchmarkError(
                f"{self.kind} {name!r} is registered twice: {self._entries[name]!r} and {entry!r}"
            )
        self._entries[name] = entry

    def get(self, name: str) -> T:
        """The entry called ``name``, importing it if it was registered as a string."""
        if name not in self._entries:
            close = difflib.get_close_matches(name, self._entries, n=3, cutoff=0.4)
            hint = f"did you mean {', '.join(map(repr, close))}? " if close else ""
            raise UnknownNameError(
                f"unknown {self.kind} {name!r}; {hint}known: {', '.join(sorted(self._entries))}"
            )
        entry = self._entries[name]
        if isinstance(entry, str):
            module, _, attribute = entry.partition(":")
            entry = getattr(importlib.import_module(module), attribute)
            self._entries[name] = entry
        return entry  # type: ignore[return-value]

    def names(self) -> list[str]:
        """All registered names, sorted."""
        return sorted(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())
