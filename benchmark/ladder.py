"""The shift-severity ladder: evaluation sets of increasing shift, and every entry scored on each.

A simulated dataset root may hold, besides its canonical splits, a ladder written by the generator::

    <root>/ladder/ladder.json
    <root>/ladder/<folder>/evaluation_pb/<shard>/<scene>.pb
    <root>/ladder/<folder>/evaluation_tags.txt

``ladder.json`` is ``{"schema_version": 1, "levels": [{"level": 0, "name": "none", "folder": "0-none",
"description": "..."}, ...]}``; level 0 is no shift, higher levels are more severe. Each level folder is a
dataset root holding only ``evaluation``; its ground truth is all of its scenes (``is_ood`` False).

An entry's ladder submissions are one file per level, ``<submissions>/<level folder>/<entry>.npz`` (or
``.pb``), each scored on its level's requests alone. Every entry must have a file on every level: a
curve with a missing level would compare an entry with itself on different sets, so a missing
``(entry, level)`` is an error listing every one missing rather than a gap in the figure.
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.errors import BenchmarkError, InvalidInputError, Problem
from benchmark.formats import GroundTruth, UnreadableFileError, load_ground_truth, load_submission
from benchmark.io import file_sha256
from benchmark.json_values import json_safe
from benchmark.leaderboard.collect import SUBMISSION_SUFFIXES, display_name
from benchmark.leaderboard.columns import COLUMNS_BY_KEY, RANK_ORDER, Column, Estimate
from benchmark.provenance import provenance
from benchmark.results import SubsetResult

LADDER_SCHEMA_VERSION = 1
LADDER_FOLDER = "ladder"
LADDER_FILE = "ladder.json"
EVALUATION_FOLDER = "evaluation"  # the one dataset folder of every level
# the ranked columns of the leaderboard that the ladder follows, all lower-is-better, on the full level set
LADDER_COLUMNS: tuple[Column, ...] = tuple(COLUMNS_BY_KEY[k] for k in ("r_auc_cnll", "cnll", "min_ade", "min_fde"))
_LEVEL_KEYS = {"level": int, "name": str, "folder": str, "description": str}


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


@dataclass(frozen=True)
class LevelTruth:
    """The ground truth a level was scored against: where it came from, its requests and scenes."""

    level: int
    ground_truth: str
    n_requests: int
    n_scenes: int


@dataclass(frozen=True)
class LadderEntry:
    """An entry: its id (the file stem, the same on every level) and its display name (untrusted text)."""

    entry_id: str
    name: str


@dataclass(frozen=True)
class LadderScore:
    """One entry on one level.

    Attributes:
        entry_id, level: which.
        file, sha256: the submission file scored and its hex sha256.
        n, n_scenes: requests and scenes of the level.
        cells: key of each of ``LADDER_COLUMNS`` -> value with its 95% scene-bootstrap interval (NaN ends
            without resamples, NaN value where undefined).
    """

    entry_id: str
    level: int
    file: str
    sha256: str
    n: int
    n_scenes: int
    cells: Mapping[str, Estimate]


@dataclass(frozen=True, eq=False)
class LadderResult:
    """Every entry scored on every level of a ladder.

    Attributes:
        ladder: the ladder. truths: one per level, in level order.
        entries: in the leaderboard's order on the least severe level (R-AUC cNLL, then cNLL, then minADE,
            then entry id; lower first, undefined last).
        scores: one per (entry, level), entries in order and levels in order within each.
        submissions_dir: the folder of the ladder submissions.
        n_resamples, seed: of every scene-bootstrap interval (each level resampled on its own scenes).
        provenance: schema/package version and git commit. schema_version: of the JSON form.
    """

    ladder: Ladder
    truths: tuple[LevelTruth, ...]
    entries: tuple[LadderEntry, ...]
    scores: tuple[LadderScore, ...]
    submissions_dir: str
    n_resamples: int
    seed: int
    provenance: Mapping[str, Any] = field(default_factory=provenance)
    schema_version: int = LADDER_SCHEMA_VERSION

    def score(self, entry_id: str, level: int) -> LadderScore:
        """The score of ``entry_id`` on ``level``."""
        found = [s for s in self.scores if s.entry_id == entry_id and s.level == level]
        if not found:
            raise BenchmarkError(f"no ladder score for entry {entry_id!r} on level {level}")
        return found[0]

    def to_json_dict(self) -> dict[str, Any]:
        """A JSON-able dict of the whole record (NaN written as null)."""
        return json_safe({
            "schema_version": self.schema_version,
            **{k: v for k, v in self.provenance.items() if k != "schema_version"},
            "config": {"n_resamples": self.n_resamples, "seed": self.seed, "confidence": 0.95, "subset": "full"},
            "ladder": str(self.ladder.root), "submissions": self.submissions_dir,
            "levels": [{**asdict(lv), **asdict(t)} for lv, t in zip(self.ladder.levels, self.truths, strict=True)],
            "columns": [asdict(c) for c in LADDER_COLUMNS],
            "entries": [asdict(e) for e in self.entries],
            "scores": [asdict(s) for s in self.scores],
        })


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
    folder = root if (root / LADDER_FILE).is_file() else root / LADDER_FOLDER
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


def ladder_submissions(ladder: Ladder, submissions_dir: str | os.PathLike[str]) -> dict[str, dict[int, Path]]:
    """The submission file of every entry on every level: entry id -> level -> file.

    Raises:
        BenchmarkError: the folder does not exist or holds no submission on any level.
        InvalidInputError: every (entry, level) without a file, folders that are no level of the ladder, and
            two files of one entry on one level (``a.npz`` and ``a.pb``), one line each.
    """
    root = Path(submissions_dir)
    if not root.is_dir():
        raise BenchmarkError(f"ladder submissions folder {root} does not exist")
    known = [lv.folder for lv in ladder.levels]
    problems = [Problem("unknown_level", f"{p} is not a level folder of {ladder.root / LADDER_FILE}; levels: {known}")
                for p in sorted(root.iterdir()) if p.is_dir() and p.name not in known and not p.name.startswith(".")]
    files: dict[str, dict[int, Path]] = {}
    for lv in ladder.levels:
        folder = root / lv.folder
        for path in sorted(folder.iterdir()) if folder.is_dir() else []:
            if not path.is_file() or path.suffix not in SUBMISSION_SUFFIXES or path.name.startswith("."):
                continue
            if lv.level in files.get(path.stem, {}):
                problems.append(Problem("duplicate_entry", f"entry {path.stem!r} has two files on level {lv.level}: "
                                        f"{files[path.stem][lv.level].name} and {path.name} in {folder}"))
            files.setdefault(path.stem, {}).setdefault(lv.level, path)
    if not files:
        raise BenchmarkError(f"no ladder submissions (*{', *'.join(SUBMISSION_SUFFIXES)}) in {root}/<level folder>/ "
                             f"for any level folder of {known}")
    problems += [Problem("missing_submission", f"entry {entry_id!r} has no submission on level {lv.level} "
                         f"({lv.name!r}): expected {root / lv.folder / entry_id}.npz")
                 for entry_id, levels in sorted(files.items()) for lv in ladder.levels if lv.level not in levels]
    if problems:
        raise InvalidInputError(f"ladder submissions {root}", problems)
    return files


def _problems_of(error: BenchmarkError, where: str) -> list[Problem]:
    """``error`` as one-line problems, each naming the file it concerns."""
    if isinstance(error, UnreadableFileError):  # its one line names the file
        return [Problem("unreadable", str(error))]
    if isinstance(error, InvalidInputError):
        return [Problem(p.kind, f"{error.source}: {p.message}", p.key) for p in error.problems]
    return [Problem("invalid", f"{where}: {error}")]


def _ground_truth(level: LadderLevel, given: GroundTruth | str | os.PathLike[str] | None,
                  workers: int) -> tuple[GroundTruth, str]:
    """The level's ground truth and where it came from: ``given``, else all scenes of its evaluation folder."""
    if given is not None:
        return (given, given.source) if isinstance(given, GroundTruth) else (load_ground_truth(given), os.fspath(given))
    scenes = level.path / f"{EVALUATION_FOLDER}_pb"
    if not scenes.is_dir():
        raise BenchmarkError(f"level folder {level.path} has no {EVALUATION_FOLDER}_pb/ of scenes")
    from benchmark.data.ground_truth import ground_truth_for  # the scene reader is needed only here

    return ground_truth_for(level.path, EVALUATION_FOLDER, workers=workers), str(scenes)


def _estimate(value: float | None, interval: Any) -> Estimate:
    ends = (math.nan, math.nan) if interval is None else (interval.low, interval.high)
    return Estimate(*(math.nan if x is None else float(x) for x in (value, *ends)))


def _cells(subset: SubsetResult) -> dict[str, Estimate]:
    """The ``LADDER_COLUMNS`` of one evaluated subset."""
    summaries = {c.key: subset.metrics[c.metric] for c in LADDER_COLUMNS}
    return {c.key: _estimate(summaries[c.key].r_auc, summaries[c.key].r_auc_ci95) if c.statistic == "r_auc"
            else _estimate(summaries[c.key].mean, summaries[c.key].ci95) for c in LADDER_COLUMNS}


def _rank_key(score: LadderScore) -> tuple[float | str, ...]:
    values = (score.cells[k].value for k in RANK_ORDER)
    return (*(v if math.isfinite(v) else math.inf for v in values), score.entry_id)  # undefined ranks last


def score_ladder(ladder: Ladder, submissions_dir: str | os.PathLike[str], *, n_resamples: int = 1000, seed: int = 0,
                 ground_truths: Mapping[str, GroundTruth | str | os.PathLike[str]] | None = None,
                 workers: int = 1) -> LadderResult:
    """Score every entry's submission on every level of ``ladder`` with :func:`benchmark.evaluate.evaluate`.

    Each level's ground truth is computed once; every submission is checked against it (its keys exactly
    the level's requests). Every entry must have a file on every level: an entry is never shown on only
    some levels (see the module docstring). All problems of all inputs are reported together, and nothing
    more is scored once one is found; scores are not cached. Cells are on the whole level set: R-AUC of cNLL and the means of cNLL, minADE and minFDE
    (metres), all lower-is-better, each with its 95% scene-bootstrap interval (``n_resamples`` resamples
    of the level's scenes drawn with ``seed``; the same seed on every level and entry).

    Args:
        ladder: from :func:`read_ladder`.
        submissions_dir: holds ``<level folder>/<entry>.npz`` for every entry and level (see the module).
        n_resamples, seed: the scene bootstrap (0 resamples: NaN interval ends).
        ground_truths: level folder -> a loaded ground truth or a ground-truth file, used instead of all
            scenes of ``<level>/evaluation_pb``.
        workers: processes for reading scenes, threads for the per-request metrics (no effect on results).

    Raises:
        BenchmarkError: no submissions at all.
        InvalidInputError: missing (entry, level) files, ground truths for unknown levels, invalid ground
            truths or submissions; every problem in one error, one line each.
    """
    from benchmark.evaluate import evaluate

    files = ladder_submissions(ladder, submissions_dir)
    folders = [lv.folder for lv in ladder.levels]
    problems = [Problem("unknown_level", f"ground truth given for {k!r}, which is no level folder of {folders}")
                for k in (ground_truths or {}) if k not in folders]
    truths: dict[int, tuple[GroundTruth, str]] = {}
    for lv in ladder.levels:
        try:
            truths[lv.level] = _ground_truth(lv, (ground_truths or {}).get(lv.folder), workers)
        except BenchmarkError as error:
            problems += _problems_of(error, f"ground truth of level {lv.level} ({lv.folder})")
    scores, names = [], {}
    for lv in (lv for lv in ladder.levels if lv.level in truths):
        for entry_id, path in ((e, levels[lv.level]) for e, levels in files.items()):
            try:
                submission = load_submission(path, ground_truth=truths[lv.level][0])
            except BenchmarkError as error:
                problems += _problems_of(error, str(path))
                continue
            if not problems:  # once a problem is found the rest is only checked
                names.setdefault(entry_id, display_name(submission.metadata, path))
                full = evaluate(submission, truths[lv.level][0], n_resamples=n_resamples, seed=seed, f_metrics=(),
                                r_auc_intervals=("cnll",), workers=workers).subsets["full"]
                scores.append(LadderScore(entry_id, lv.level, str(path), file_sha256(path), full.n, full.n_scenes,
                                          _cells(full)))
    if problems:
        raise InvalidInputError(f"ladder {ladder.root / LADDER_FILE}", problems)
    order = [s.entry_id for s in sorted((s for s in scores if s.level == ladder.levels[0].level), key=_rank_key)]
    position = {lv.level: i for i, lv in enumerate(ladder.levels)}
    scores.sort(key=lambda s: (order.index(s.entry_id), position[s.level]))
    level_truths = tuple(LevelTruth(lv.level, truths[lv.level][1], truths[lv.level][0].n,
                                    int(np.unique(truths[lv.level][0].scene_id).size)) for lv in ladder.levels)
    return LadderResult(ladder, level_truths, tuple(LadderEntry(e, names[e]) for e in order), tuple(scores),
                        str(submissions_dir), n_resamples, seed)
