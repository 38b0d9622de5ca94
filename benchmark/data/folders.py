"""Dataset folders in the Shifts layout: ``<root>/<folder>_pb/<shard>/<scene>.pb`` + ``<root>/<folder>_tags.txt``.

Scene files are read in sorted order: shards sorted by name, then file names sorted. Line ``i`` of
the tags file is a JSON object with the scene tags of scene file ``i`` as enum names, fields whose
value is the enum's zero omitted, e.g. ``{"day_time": "kNight", "season": "kSummer", "track":
"Moscow", "precipitation": "kNoPrecipitation"}``. The real download has the folders ``train``,
``development`` and ``evaluation``.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from benchmark.data.arrays import SCENE_TAG_FIELDS, scene_tags_dict
from benchmark.data.errors import SceneError
from benchmark.errors import BenchmarkError
from benchmark.formats import shifts_pb2
from benchmark.io import atomic_write_text

PB_SUFFIX = "_pb"
TAGS_SUFFIX = "_tags.txt"
_ENUMS = {f.name: f.enum_type for f in shifts_pb2.SceneTags.DESCRIPTOR.fields}


def split_dir(root: str | os.PathLike[str], folder: str) -> Path:
    """``<root>/<folder>_pb``."""
    return Path(root) / f"{folder}{PB_SUFFIX}"


def tags_path(root: str | os.PathLike[str], folder: str) -> Path:
    """``<root>/<folder>_tags.txt``."""
    return Path(root) / f"{folder}{TAGS_SUFFIX}"


def folder_names(root: str | os.PathLike[str]) -> list[str]:
    """Names of the scene folders under ``root`` (``development`` for ``development_pb``), sorted."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise BenchmarkError(f"{root} is a file; expected a dataset folder (<root>/<split>_pb/ and <split>_tags.txt)")
    if not root.is_dir():
        raise BenchmarkError(f"dataset folder {root} does not exist")
    return sorted(p.name[: -len(PB_SUFFIX)] for p in root.iterdir() if p.is_dir() and p.name.endswith(PB_SUFFIX))


def list_scene_files(root: str | os.PathLike[str], folder: str) -> list[tuple[str, int, int]]:
    """Scene files of a folder in the canonical order, with their size and modification time.

    Returns:
        (path relative to ``root``, size in bytes, mtime in ns) per ``.pb`` file: shards sorted,
        then file names sorted.

    Raises:
        BenchmarkError: the folder is missing, or holds ``.pb`` files outside shard sub-folders
            (they would otherwise be left out without a word).
    """
    base = split_dir(root, folder)
    if not base.is_dir():
        raise BenchmarkError(f"scene folder {base} does not exist (expected <root>/<split>_pb/<shard>/*.pb)")
    loose = sorted(e.name for e in os.scandir(base) if e.is_file() and e.name.endswith(".pb"))
    if loose:
        raise BenchmarkError(f"{base}: {len(loose)} .pb file(s) outside shard sub-folders (e.g. {loose[0]}); "
                             "scenes must be in <split>_pb/<shard>/")
    out = []
    for shard in sorted(e.name for e in os.scandir(base) if e.is_dir()):
        entries = sorted((e.name, e) for e in os.scandir(base / shard) if e.name.endswith(".pb") and e.is_file())
        for name, entry in entries:
            st = entry.stat()
            out.append((f"{base.name}/{shard}/{name}", st.st_size, st.st_mtime_ns))
    return out


def tags_line(tags: shifts_pb2.SceneTags) -> str:
    """One tags-file line: the non-zero fields as enum names, in field order."""
    return json.dumps({k: v for k, v in scene_tags_dict(tags).items() if _ENUMS[k].values_by_name[v].number != 0})


def parse_tags_line(line: str, path: str | os.PathLike[str], line_no: int) -> dict[str, str]:
    """A tags-file line as field -> enum name, omitted fields filled with the enum's zero name.

    Raises:
        SceneError: kind ``"bad_tags"`` naming the file and line for bad JSON, an unknown field or
            a value that is not a name of the field's enum.
    """
    try:
        raw = json.loads(line)
    except json.JSONDecodeError as error:
        raise SceneError("bad_tags", f"line {line_no} is not JSON: {error.msg}", path=path) from None
    if not isinstance(raw, dict):
        raise SceneError("bad_tags", f"line {line_no} must be a JSON object; got {type(raw).__name__}", path=path)
    out = {name: _ENUMS[name].values_by_number[0].name for name in SCENE_TAG_FIELDS}
    for key, value in raw.items():
        if key not in _ENUMS:
            raise SceneError("bad_tags", f"line {line_no}: unknown tag {key!r}; known: {', '.join(SCENE_TAG_FIELDS)}",
                             path=path)
        if not isinstance(value, str) or value not in _ENUMS[key].values_by_name:
            names = ", ".join(_ENUMS[key].values_by_name)
            raise SceneError("bad_tags", f"line {line_no}: {key} = {value!r} is not one of {names}", path=path)
        out[key] = value
    return out


def read_tags_file(root: str | os.PathLike[str], folder: str, expected: int) -> list[dict[str, str]]:
    """The scene tags of a folder, one dict per scene file in sorted order.

    Args:
        root: dataset root.
        folder: folder name (``train`` for ``train_pb``).
        expected: the number of scene files; the file must have exactly that many lines.

    Raises:
        SceneError: kind ``"tags_count"`` when the line count differs from ``expected`` (naming both
            numbers and the file), ``"missing_tags"`` when the file is absent, or a bad line.
    """
    path = tags_path(root, folder)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise SceneError("missing_tags", f"tags file is missing; expected one line per scene file of "
                         f"{split_dir(root, folder)}", path=path) from None
    if lines and not lines[-1].strip():
        lines = lines[:-1]
    if len(lines) != expected:
        raise SceneError("tags_count", f"has {len(lines)} lines but {split_dir(root, folder).name} has {expected} "
                         "scene files; expected one line per scene file, in sorted file order", path=path)
    return [parse_tags_line(line, path, i + 1) for i, line in enumerate(lines)]


def write_dataset_split(
    root: str | os.PathLike[str],
    folder: str,
    scenes: Iterable[shifts_pb2.Scene],
    *,
    shard_size: int = 1000,
    names: Callable[[int], str] | None = None,
    shard_digits: int = 4,
) -> int:
    """Write scenes as a dataset folder in the Shifts layout, with its tags file.

    Scene ``i`` goes to ``<root>/<folder>_pb/<i // shard_size:04d>/<i:07d>.pb`` (with ``names``,
    ``<names(i)>.pb``), so sorted file order is the order given as long as the names sort in it; the
    tags file gets one line per scene from ``scene.scene_tags``. The
    scenes are written into a temporary folder beside the target, which is renamed into place when
    all are written, and then the tags file is written atomically: a reader never sees a partial
    folder. Scenes are consumed one at a time (a generator is fine).

    Args:
        root: dataset root (created if needed).
        folder: folder name, e.g. ``"train"``, ``"development"``, ``"evaluation"``.
        scenes: the scenes, in order.
        shard_size: scene files per shard sub-folder.
        names: the file name (without ``.pb``) of scene ``i``; default its position, zero-padded to 7 digits.
        shard_digits: zero-padded width of the shard folder names.

    Returns:
        The number of scenes written.

    Raises:
        BenchmarkError: ``<folder>_pb`` already exists (remove it first; folders are not merged).
    """
    if shard_size < 1:
        raise ValueError(f"shard_size must be >= 1; got {shard_size}")
    root = Path(root)
    final = split_dir(root, folder)
    if final.exists():
        raise BenchmarkError(f"{final} already exists; remove it to write the split again")
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", dir=root))
    tmp.chmod(0o755)  # mkdtemp makes it private; a dataset is meant to be read by others
    lines = []
    try:
        for i, scene in enumerate(scenes):
            shard = tmp / f"{i // shard_size:0{shard_digits}d}"
            if i % shard_size == 0:
                shard.mkdir()
            (shard / f"{names(i) if names else f'{i:07d}'}.pb").write_bytes(scene.SerializeToString())
            lines.append(tags_line(scene.scene_tags))
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    atomic_write_text(tags_path(root, folder), "".join(line + "\n" for line in lines))
    tags_path(root, folder).chmod(0o644)
    return len(lines)
