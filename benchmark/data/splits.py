"""Named splits (the canonical partition of the Shifts code, ``sdc/filters.py``) and tag filters.

=============  ============  ==============================  ===========================================  ======
split          folder        track                           precipitation                                is_ood
=============  ============  ==============================  ===========================================  ======
train          train         Moscow                          kNoPrecipitation                             no
dev_in         development   Moscow                          kNoPrecipitation                             no
dev_shifted    development   Skolkovo, Modiin, Innopolis     kNoPrecipitation, kRain, kSnow               yes
eval_in        evaluation    Moscow                          kNoPrecipitation                             no
eval_shifted   evaluation    AnnArbor, TelAviv               kNoPrecipitation, kRain, kSnow               yes
=============  ============  ==============================  ===========================================  ======

``dev`` and ``eval`` are the unions of their in-distribution and shifted parts (sleet is excluded
from eval_shifted, as the official code does). Any other scene folder of the root can be named by
its folder name (``development``) and gives all of its scenes, with is_ood False.

A folder whose tags carry none of the partition fields (``PARTITION_TAGS``), such as a public
challenge copy, cannot be partitioned: ``dev`` and ``eval`` then give all of its scenes with is_ood
False (unknown), and the parts (``eval_in``, ``eval_shifted``, ...) raise.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.data.arrays import SCENE_TAG_FIELDS, TRAJECTORY_TAGS
from benchmark.data.folders import folder_names, tags_path
from benchmark.data.index import FolderIndex, load_folder_index
from benchmark.errors import BenchmarkError
from benchmark.formats import shifts_pb2

SceneFilter = Mapping[str, "str | Collection[str]"] | Callable[[dict[str, str]], bool]
TrajectoryFilter = Collection[str] | Callable[[list[str]], bool]


@dataclass(frozen=True)
class SplitPart:
    """Scenes of ``folder`` whose track and precipitation are among the given enum names."""

    folder: str
    tracks: frozenset[str]
    precipitation: frozenset[str]
    is_ood: bool


PARTITION_TAGS = ("track", "precipitation")  # the scene tags the canonical partition reads
_ZERO_NAMES = {f.name: f.enum_type.values_by_number[0].name for f in shifts_pb2.SceneTags.DESCRIPTOR.fields}

# the canonical partition's tracks and precipitations (the simulated world plans its cities from these)
IN_DISTRIBUTION_TRACK = "Moscow"
IN_DISTRIBUTION_PRECIPITATION = "kNoPrecipitation"
DEV_SHIFTED_TRACKS = ("Skolkovo", "Innopolis", "Modiin")
EVAL_SHIFTED_TRACKS = ("AnnArbor", "TelAviv")
SHIFTED_PRECIPITATIONS = ("kNoPrecipitation", "kRain", "kSnow")  # sleet is left out, as the official code does
_IN = frozenset({IN_DISTRIBUTION_TRACK}), frozenset({IN_DISTRIBUTION_PRECIPITATION})
_WET = frozenset(SHIFTED_PRECIPITATIONS)
SPLITS: dict[str, tuple[SplitPart, ...]] = {
    "train": (SplitPart("train", *_IN, False),),
    "dev_in": (SplitPart("development", *_IN, False),),
    "dev_shifted": (SplitPart("development", frozenset(DEV_SHIFTED_TRACKS), _WET, True),),
    "eval_in": (SplitPart("evaluation", *_IN, False),),
    "eval_shifted": (SplitPart("evaluation", frozenset(EVAL_SHIFTED_TRACKS), _WET, True),),
}
SPLITS["dev"] = SPLITS["dev_in"] + SPLITS["dev_shifted"]
SPLITS["eval"] = SPLITS["eval_in"] + SPLITS["eval_shifted"]


@dataclass(frozen=True, eq=False)
class RequestIndex:
    """The valid requests of a named split, row ``i`` = request ``i``, grouped by scene in file order.

    Attributes:
        root: dataset root.
        split: the split's name.
        scene_file: (S,) str paths relative to ``root``.
        scene_id: (S,) str.
        scene_tags: tag field -> (S,) str enum names.
        scene_is_ood: (S,) bool.
        has_future: (S,) bool.
        request_scene: (N,) int64 row of the request's scene, non-decreasing.
        track_id: (N,) int64.
        trajectory_tags: (N, 10) bool, column j = ``TRAJECTORY_TAGS[j]``.
        skipped: requests or scenes left out per reason, over the whole folder read.
        fingerprint: the folder index's fingerprint (changes when any scene file or the tags file does).
    """

    root: Path
    split: str
    scene_file: np.ndarray
    scene_id: np.ndarray
    scene_tags: dict[str, np.ndarray]
    scene_is_ood: np.ndarray
    has_future: np.ndarray
    request_scene: np.ndarray
    track_id: np.ndarray
    trajectory_tags: np.ndarray
    skipped: dict[str, int]
    fingerprint: str = ""

    @property
    def n(self) -> int:
        """Number of requests N."""
        return int(self.track_id.shape[0])

    @property
    def num_scenes(self) -> int:
        """Number of scenes S (scenes without a valid request included)."""
        return int(self.scene_id.shape[0])

    @property
    def is_ood(self) -> np.ndarray:
        """(N,) bool."""
        return self.scene_is_ood[self.request_scene]

    @property
    def request_scene_id(self) -> np.ndarray:
        """(N,) str scene id of each request."""
        return self.scene_id[self.request_scene]

    def scene_path(self, s: int) -> Path:
        """Absolute path of scene ``s``."""
        return self.root / str(self.scene_file[s])

    def request_tags(self) -> dict[str, np.ndarray]:
        """Per-request tag columns in the :class:`~benchmark.formats.GroundTruth` form: scene tags as (N,)
        enum-name strings, trajectory tags as (N,) bool named by the enum."""
        out = {k: v[self.request_scene] for k, v in self.scene_tags.items()}
        out.update({name: self.trajectory_tags[:, j].copy() for j, name in enumerate(TRAJECTORY_TAGS)})
        return out

    def select(self, scenes: np.ndarray | None = None, requests: np.ndarray | None = None) -> RequestIndex:
        """A sub-index keeping the scenes where ``scenes`` (S,) and the requests where ``requests`` (N,) is True."""
        keep_s = np.ones(self.num_scenes, bool) if scenes is None else np.asarray(scenes, bool)
        keep_r = keep_s[self.request_scene] & (True if requests is None else np.asarray(requests, bool))
        new_row = np.cumsum(keep_s) - 1
        return RequestIndex(
            root=self.root, split=self.split, scene_file=self.scene_file[keep_s], scene_id=self.scene_id[keep_s],
            scene_tags={k: v[keep_s] for k, v in self.scene_tags.items()}, scene_is_ood=self.scene_is_ood[keep_s],
            has_future=self.has_future[keep_s], request_scene=new_row[self.request_scene[keep_r]],
            track_id=self.track_id[keep_r], trajectory_tags=self.trajectory_tags[keep_r], skipped=dict(self.skipped),
            fingerprint=self.fingerprint,
        )

    def filter(
        self, scene_filter: SceneFilter | None = None, trajectory_filter: TrajectoryFilter | None = None
    ) -> RequestIndex:
        """Keep the scenes passing ``scene_filter`` and the requests passing ``trajectory_filter``.

        Args:
            scene_filter: ``{"track": "Moscow", "precipitation": {"kRain", "kSnow"}}`` (every field
                must be one of its values), or a callable on the scene-tags dict, as the official code takes.
            trajectory_filter: tag names (a request passes when it has any of them), or a callable on
                the request's list of tag names.
        """
        scenes = None if scene_filter is None else scene_tag_mask(self.scene_tags, scene_filter)
        requests = None if trajectory_filter is None else trajectory_tag_mask(self.trajectory_tags, trajectory_filter)
        return self.select(scenes, requests)


def scene_tag_mask(tags: Mapping[str, np.ndarray], scene_filter: SceneFilter) -> np.ndarray:
    """(S,) bool of the scenes passing ``scene_filter`` (see :meth:`RequestIndex.filter`)."""
    n = len(next(iter(tags.values()))) if tags else 0
    if callable(scene_filter):
        return np.array([bool(scene_filter({k: str(tags[k][s]) for k in tags})) for s in range(n)], dtype=bool)
    mask = np.ones(n, dtype=bool)
    for key, allowed in scene_filter.items():
        if key not in SCENE_TAG_FIELDS:
            raise BenchmarkError(f"unknown scene tag {key!r} in filter; known: {', '.join(SCENE_TAG_FIELDS)}")
        mask &= np.isin(tags[key], [allowed] if isinstance(allowed, str) else list(allowed))
    return mask


def trajectory_tag_mask(trajectory_tags: np.ndarray, trajectory_filter: TrajectoryFilter) -> np.ndarray:
    """(N,) bool of the requests passing ``trajectory_filter`` (see :meth:`RequestIndex.filter`)."""
    if callable(trajectory_filter):
        names = np.array(TRAJECTORY_TAGS)
        return np.array([bool(trajectory_filter(list(names[row]))) for row in trajectory_tags], dtype=bool)
    unknown = [t for t in trajectory_filter if t not in TRAJECTORY_TAGS]
    if unknown:
        raise BenchmarkError(f"unknown trajectory tag(s) {unknown} in filter; known: {', '.join(TRAJECTORY_TAGS)}")
    return trajectory_tags[:, [TRAJECTORY_TAGS.index(t) for t in trajectory_filter]].any(axis=1)


def split_parts(root: str | os.PathLike[str], split: str) -> tuple[SplitPart, ...]:
    """The parts of ``split``: a canonical name, or a folder name for all of that folder's scenes.

    Raises:
        BenchmarkError: unknown name; the message suggests close names and lists the known ones.
    """
    if split in SPLITS:
        return SPLITS[split]
    folders = folder_names(root)
    if split in folders:
        return (SplitPart(split, frozenset(), frozenset(), False),)
    known = sorted(SPLITS) + [f for f in folders if f not in SPLITS]
    close = difflib.get_close_matches(split, known, n=3, cutoff=0.5)
    hint = f"did you mean {', '.join(map(repr, close))}? " if close else ""
    raise BenchmarkError(f"unknown split {split!r} for {root}; {hint}known: {', '.join(known)}")


def _part_mask(index: FolderIndex, part: SplitPart) -> np.ndarray:
    if not part.tracks:
        return index.usable.copy()
    return index.usable & np.isin(index.tags["track"], list(part.tracks)) & np.isin(
        index.tags["precipitation"], list(part.precipitation))


def open_split(
    root: str | os.PathLike[str],
    split: str,
    *,
    scene_filter: SceneFilter | None = None,
    trajectory_filter: TrajectoryFilter | None = None,
    skip_invalid: bool = False,
    cache: bool = True,
    workers: int | None = None,
) -> RequestIndex:
    """The valid requests of a named split (see the module docstring), optionally filtered.

    Args:
        root: dataset root holding ``<folder>_pb`` and ``<folder>_tags.txt``.
        split: ``train``, ``dev_in``, ``dev_shifted``, ``dev``, ``eval_in``, ``eval_shifted``, ``eval``,
            or a folder name.
        scene_filter, trajectory_filter: as :meth:`RequestIndex.filter`.
        skip_invalid, cache, workers: as :func:`~benchmark.data.index.load_folder_index`.

    Raises:
        BenchmarkError: unknown split or malformed folder.
        InvalidInputError: unusable scenes or requests and not ``skip_invalid``.
    """
    index = _select(Path(root), split, split_parts(root, split), skip_invalid, cache, workers)
    return index.filter(scene_filter, trajectory_filter)


def open_folder(
    root: str | os.PathLike[str], folder: str, *, skip_invalid: bool = False, cache: bool = True,
    workers: int | None = None,
) -> RequestIndex:
    """Every usable scene of ``<root>/<folder>_pb`` and its valid requests, unfiltered (is_ood False),
    even where ``folder`` is also a split name (``train``)."""
    part = SplitPart(folder, frozenset(), frozenset(), False)
    return _select(Path(root), folder, (part,), skip_invalid, cache, workers)


def is_partitioned(tags: Mapping[str, np.ndarray]) -> bool:
    """Whether any scene of a folder's tags (field -> (S,) enum names) sets a partition field."""
    return any(bool(np.any(tags[k] != _ZERO_NAMES[k])) for k in PARTITION_TAGS)


def _whole_folder_hint(folder: str) -> str:
    names = [n for n, p in SPLITS.items() if p[0].folder == folder and len({q.is_ood for q in p}) == 2]
    names += [] if folder in SPLITS else [folder]
    if not names:
        return f"read all of its scenes with open_folder(root, {folder!r})"
    return f"read all of its scenes as split {' or '.join(map(repr, names))}"


def _select(root: Path, split: str, parts: tuple[SplitPart, ...], skip_invalid: bool, cache: bool,
            workers: int | None) -> RequestIndex:
    folder = parts[0].folder  # every split reads one folder; unions are of parts of that folder
    index = load_folder_index(root, folder, skip_invalid=skip_invalid, cache=cache, workers=workers)
    keep = np.zeros(index.files.shape[0], bool)
    ood = np.zeros(index.files.shape[0], bool)
    if any(part.tracks for part in parts) and not is_partitioned(index.tags):
        if len({part.is_ood for part in parts}) < 2:  # a part, not a union of both sides
            raise BenchmarkError(
                f"split {split!r} selects scenes of {folder} by {' and '.join(PARTITION_TAGS)}, which no line of "
                f"{tags_path(root, folder)} sets (a public challenge copy?); {_whole_folder_hint(folder)}")
        keep = index.usable.copy()  # the union over a folder without partition tags: all of it, shift unknown
    else:
        for part in parts:
            mask = _part_mask(index, part)
            keep |= mask
            ood |= mask & part.is_ood
    return RequestIndex(
        root=root, split=split, scene_file=index.files, scene_id=index.scene_id, scene_tags=index.tags,
        scene_is_ood=ood, has_future=index.has_future, request_scene=index.request_scene,
        track_id=index.track_id, trajectory_tags=index.trajectory_tags, skipped=index.skipped,
        fingerprint=index.fingerprint,
    ).select(keep)
