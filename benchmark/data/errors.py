"""The error raised for an unusable scene file, scene or request; it names all three."""

from __future__ import annotations

from pathlib import Path

from benchmark.errors import BenchmarkError, Problem


class SceneError(BenchmarkError):
    """A scene file, a scene or one of its requests cannot be used.

    The message is one line: ``"<file>: scene '<id>', track <id>: <what is wrong>"``, with the parts
    that are known. ``kind`` is a short category (``"corrupt_scene"``, ``"track_missing"``, ...) that
    the ``--skip-invalid`` summaries count.

    Args:
        kind: short machine-readable category.
        message: what was expected and what was found.
        path: the scene file, when known.
        scene_id: the scene, when known.
        track_id: the request's track, when the problem concerns one request.
    """

    def __init__(
        self,
        kind: str,
        message: str,
        *,
        path: str | Path | None = None,
        scene_id: str | None = None,
        track_id: int | None = None,
    ) -> None:
        self.kind = kind
        self.message = message
        self.path = None if path is None else str(path)
        self.scene_id = scene_id
        self.track_id = None if track_id is None else int(track_id)
        super().__init__(self._text())

    def _text(self) -> str:
        where = []
        if self.scene_id is not None:
            where.append(f"scene {self.scene_id!r}")
        if self.track_id is not None:
            where.append(f"track {self.track_id}")
        parts = [p for p in (self.path, ", ".join(where)) if p]
        return ": ".join(parts + [self.message])

    def at(self, path: str | Path) -> SceneError:
        """The same error, naming ``path`` as the file it was found in."""
        return SceneError(self.kind, self.message, path=path, scene_id=self.scene_id, track_id=self.track_id)

    def problem(self) -> Problem:
        """This error as a :class:`~benchmark.errors.Problem` for a one-pass report."""
        key = (self.scene_id, self.track_id) if self.scene_id is not None and self.track_id is not None else None
        text = f"{self.path}: {self.message}" if self.path else self.message
        if self.scene_id is not None and key is None:
            text = f"{text} [scene {self.scene_id!r}]"
        return Problem(self.kind, text, key)
