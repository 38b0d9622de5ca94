"""Reading and writing one Shifts ``Scene`` protobuf file."""

from __future__ import annotations

import os
from pathlib import Path

from google.protobuf.message import DecodeError

from benchmark.data.arrays import SceneArrays, scene_to_arrays
from benchmark.data.errors import SceneError
from benchmark.formats import shifts_pb2
from benchmark.io import atomic_write_bytes

Scene = shifts_pb2.Scene


def parse_scene(data: bytes, source: str | os.PathLike[str] = "<bytes>") -> shifts_pb2.Scene:
    """Parse serialized ``Scene`` bytes.

    Args:
        data: the wire bytes of one ``neurips_dataset.Scene``.
        source: the file the bytes came from, named in errors.

    Raises:
        SceneError: kind ``"corrupt_scene"`` if the bytes are not a valid ``Scene`` (truncated
            inside a field, wrong wire types) or kind ``"empty_scene"`` for zero bytes. A file cut
            exactly at a field boundary still parses; the step-count checks of
            :func:`benchmark.data.arrays.scene_to_arrays` catch it then.
    """
    if not data:
        raise SceneError("empty_scene", "file is empty; expected a serialized Scene", path=source)
    scene = shifts_pb2.Scene()
    try:
        scene.ParseFromString(data)
    except DecodeError as error:
        raise SceneError(
            "corrupt_scene", f"not a valid Scene protobuf ({len(data)} bytes; truncated or corrupt): {error}",
            path=source,
        ) from None
    return scene


def read_scene(path: str | os.PathLike[str]) -> shifts_pb2.Scene:
    """Read one ``Scene`` from a ``.pb`` file.

    Raises:
        SceneError: the file is missing, unreadable, empty, truncated or corrupt; the message names it.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as error:
        raise SceneError("unreadable_scene", f"cannot read scene file: {error.strerror}", path=path) from None
    return parse_scene(data, path)


def read_scene_arrays(path: str | os.PathLike[str]) -> SceneArrays:
    """Read one scene file straight into :class:`~benchmark.data.arrays.SceneArrays`.

    Raises:
        SceneError: as :func:`read_scene` and :func:`~benchmark.data.arrays.scene_to_arrays`, naming the file.
    """
    try:
        return scene_to_arrays(read_scene(path))
    except SceneError as error:
        raise error.at(path) from None


def write_scene(scene: shifts_pb2.Scene, path: str | os.PathLike[str]) -> None:
    """Write one ``Scene`` to ``path`` atomically (a reader sees the old file or the whole new one)."""
    atomic_write_bytes(path, scene.SerializeToString())
