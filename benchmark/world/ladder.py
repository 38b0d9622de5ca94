"""The shift-severity ladder: evaluation sets from no shift to severe shift, beside the canonical splits.

Written by ``bench data generate --ladder`` under ``<root>/ladder/``: one folder per level in the
Shifts layout (``<folder>/evaluation_pb``, ``<folder>/evaluation_tags.txt``), whose ground truth is
all of its scenes (``is_ood`` False), and ``ladder.json`` listing the levels in order of severity::

    {"schema_version": 1, "levels": [{"level": 0, "name": "none", "folder": "0-none",
                                      "description": "..."}, ...]}

Level 0 is no shift, higher levels are more severe. This module defines that file: :func:`ladder_document`
writes it, :func:`read_ladder` reads and checks it (scoring entries on the levels is
:mod:`benchmark.leaderboard.ladder`'s). Every level is simulated afresh (its own seeds; the shifted levels
on districts of their own), so no scene of the ladder is in a canonical split. Importing this module needs
neither SUMO nor OpenCV.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from benchmark.data.splits import EVAL_SHIFTED_TRACKS, IN_DISTRIBUTION_PRECIPITATION, IN_DISTRIBUTION_TRACK
from benchmark.errors import BenchmarkError, InvalidInputError, Problem

if TYPE_CHECKING:
    from benchmark.world.presets import Preset

LADDER_DIR = "ladder"
LADDER_FILE = "ladder.json"
LADDER_SCHEMA_VERSION = 1
EVALUATION_FOLDER = "evaluation"  # the one dataset folder of every level
# shifted levels draw districts from this index on, apart from the canonical splits' districts
FRESH_DISTRICTS = 50
_LEVEL_KEYS = {"level": int, "name": str, "folder": str, "description": str}


@dataclass(frozen=True)
class Level:
    """One rung of the ladder.

    Attributes:
        level: severity rank, 0 = no shift.
        name: short name; the folder is ``<level>-<name>``.
        description: what the level changes relative to the training data.
        cities: city styles simulated (keys of ``CITIES`` or ``LADDER_CITIES``).
        weathers: precipitations simulated.
        moscow_districts: whether runs use the training districts (else fresh districts of each city).
        runs_factor: multiplies the level's runs per (city, weather) (sparse levels record more).
    """

    level: int
    name: str
    description: str
    cities: tuple[str, ...]
    weathers: tuple[str, ...]
    moscow_districts: bool = False
    runs_factor: int = 1

    @property
    def folder(self) -> str:
        """Folder of the level under ``<root>/ladder``."""
        return f"{self.level}-{self.name}"

    @property
    def split(self) -> str:
        """Name of the level's runs in the generation plan."""
        return f"ladder-{self.folder}"


@dataclass(frozen=True)
class LadderLevel:
    """One rung of the ladder: ``level`` (severity, 0 = no shift, unique), ``name`` (figure ticks), ``folder``
    (under the ladder folder and under the submissions folder), ``description`` (what is shifted) and
    ``path``, the level's dataset root ``<ladder folder>/<folder>`` holding ``evaluation``."""

    level: int
    name: str
    folder: str
    description: str
    path: Path


@dataclass(frozen=True)
class Ladder:
    """A validated ``ladder.json``: its folder and its levels, in increasing severity."""

    root: Path
    levels: tuple[LadderLevel, ...]


LEVELS: tuple[Level, ...] = (
    Level(0, "none", "Moscow's training districts at other times, no precipitation (no shift)",
          (IN_DISTRIBUTION_TRACK,), (IN_DISTRIBUTION_PRECIPITATION,), moscow_districts=True),
    Level(1, "weather", "Moscow's training districts under rain and snow (noisier tracks, slower, "
          "more cautious drivers)", (IN_DISTRIBUTION_TRACK,), ("kRain", "kSnow"), moscow_districts=True),
    Level(2, "cities", "the evaluation's shifted cities (AnnArbor, TelAviv) on districts of their own, "
          "under no precipitation, rain and snow (the default shift)",
          EVAL_SHIFTED_TRACKS, ("kNoPrecipitation", "kRain", "kSnow")),
    Level(3, "severe", "left-hand traffic on tangled sharp-angled streets with very narrow lanes, right "
          "before left and aggressive drivers, under rain and snow (families and rules never seen in training)",
          ("TelAviv-severe",), ("kRain", "kSnow"), runs_factor=3),
)


def ladder_plan(p: Preset) -> list[tuple[str, str, str, int, int, float]]:
    """(split, city, precipitation, district, run index, recorded seconds) of every ladder run.

    Levels on Moscow make ``in_distribution_runs`` runs per weather on the training districts
    (starting past those of development and evaluation); the other levels make ``shifted_runs``
    runs (times the level's ``runs_factor``) per (city, weather), each on a fresh district.
    """
    runs: list[tuple[str, str, str, int, int, float]] = []
    n = p.moscow_districts
    for lv in LEVELS:
        for j, w in enumerate(lv.weathers):
            for c in lv.cities:
                if lv.moscow_districts:
                    count = max(1, p.in_distribution_runs // len(lv.weathers))
                    districts = [(3 * (k + j * count) + 2) % n for k in range(count)]
                    runs += [(lv.split, c, w, d, districts[:k].count(d), p.in_record_s) for k, d in enumerate(districts)]
                else:
                    count = p.shifted_runs * lv.runs_factor
                    runs += [(lv.split, c, w, FRESH_DISTRICTS + j * count + i, 0, p.shifted_record_s)
                             for i in range(count)]
    return runs


def ladder_document(levels: tuple[Level, ...] = ()) -> str:
    """The text of ``ladder.json`` for ``levels`` (default: :data:`LEVELS`)."""
    items = [{"level": lv.level, "name": lv.name, "folder": lv.folder, "description": lv.description}
             for lv in levels or LEVELS]
    return json.dumps({"schema_version": LADDER_SCHEMA_VERSION, "levels": items}, indent=1) + "\n"


def _level_problems(i: int, item: Any, folder: Path) -> tuple[list[Problem], LadderLevel | None]:
    """Every problem of ``levels[i]``, and the level when it has none."""
    where = f"levels[{i}]"
    if not isinstance(item, dict):
        return [Problem("bad_level", f"{where} must be an object; got {type(item).__name__}")], None
    missing = [k for k in _LEVEL_KEYS if k not in item]
    problems = [Problem("missing_key", f"{where} lacks key(s) {', '.join(map(repr, missing))}")] if missing else []
    problems += [Problem("bad_type", f"{where}.{k} must be {kind.__name__}; got {item[k]!r}") for k, kind in
                 _LEVEL_KEYS.items() if k in item and (isinstance(item[k], bool) or not isinstance(item[k], kind))]
    level, name = item.get("level"), item.get("folder")
    if isinstance(level, int) and level < 0:
        problems.append(Problem("bad_level", f"{where}.level must be >= 0 (0 = no shift); got {level}"))
    if isinstance(name, str) and (name in ("", ".", "..") or Path(name).name != name or "\\" in name):
        problems.append(Problem("bad_folder", f"{where}.folder must be a folder name under {folder}; got {name!r}"))
    elif isinstance(name, str) and not (folder / name).is_dir():
        problems.append(Problem("missing_folder", f"{where}: level folder {folder / name} does not exist"))
    if problems:
        return problems, None
    return [], LadderLevel(level, item["name"], name, item["description"], folder / name)


def read_ladder(root: str | os.PathLike[str]) -> Ladder:
    """Read and check ``<root>/ladder/ladder.json``; ``root`` may also be the ladder folder itself.

    Returns:
        The ladder, levels sorted by ``level``.

    Raises:
        BenchmarkError: no ladder file, or it is not a JSON object (one line).
        InvalidInputError: every problem of its content in one pass, one line each: missing keys, wrong
            types, a wrong schema version, duplicate levels or folders, level folders that do not exist.
    """
    root = Path(root)
    folder = root if (root / LADDER_FILE).is_file() else root / LADDER_DIR
    path = folder / LADDER_FILE
    if not path.is_file():
        raise BenchmarkError(f"no shift-severity ladder in {root}: {path} does not exist")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        where = f"line {error.lineno}, column {error.colno}"
        raise BenchmarkError(f"{path} is not valid JSON: {error.msg} at {where}") from None
    except (OSError, UnicodeDecodeError) as error:
        raise BenchmarkError(f"cannot read {path}: {error}") from None
    if not isinstance(doc, dict):
        raise BenchmarkError(f"{path} must hold a JSON object with schema_version and levels; got {type(doc).__name__}")
    problems = []
    if doc.get("schema_version") != LADDER_SCHEMA_VERSION:
        found = repr(doc["schema_version"]) if "schema_version" in doc else "none"
        problems.append(Problem("schema_version", f"schema_version must be {LADDER_SCHEMA_VERSION}; got {found}"))
    raw = doc.get("levels")
    if not isinstance(raw, list) or not raw:
        problems.append(Problem("bad_levels", f"levels must be a non-empty list of levels; got {raw!r:.80}"))
        raw = []
    checked = [_level_problems(i, item, folder) for i, item in enumerate(raw)]
    problems += [p for found, _ in checked for p in found]
    for key in ("level", "folder"):
        counts = Counter(x[key] for x in raw if isinstance(x, dict) and isinstance(x.get(key), (int, str)))
        problems += [Problem(f"duplicate_{key}", f"{key} {value!r} appears {n} times in levels")
                     for value, n in counts.items() if n > 1]
    if problems:
        raise InvalidInputError(str(path), problems)
    return Ladder(folder, tuple(sorted((lv for _, lv in checked), key=lambda lv: lv.level)))
