"""Every entry scored on every level of a shift-severity ladder (:mod:`benchmark.world.ladder`).

An entry's ladder submissions are one file per level, ``<submissions>/<level folder>/<entry>.npz`` (or
``.pb``), each scored on its level's requests alone. Every entry must have a file on every level: a
curve with a missing level would compare an entry with itself on different sets, so a missing
``(entry, level)`` is an error listing every one missing rather than a gap in the figure.

A level is scored as a leaderboard is (:func:`~benchmark.leaderboard.entries.score_entries`, through the
score cache, with the leaderboard's scoring config); its cells are the leaderboard's headline columns on
the level's whole set, and entries are in the leaderboard's order on the least severe level.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from benchmark.errors import BenchmarkError, InvalidInputError, Problem
from benchmark.formats import GroundTruth
from benchmark.json_values import json_safe
from benchmark.leaderboard.cache import DEFAULT_CACHE_DIR, ScoreCache
from benchmark.leaderboard.cells import subset_cells
from benchmark.leaderboard.collect import folder_submissions
from benchmark.leaderboard.columns import HEADLINE_COLUMNS, Estimate
from benchmark.leaderboard.config import LeaderboardConfig
from benchmark.leaderboard.entries import ScoredEntry, score_entries
from benchmark.leaderboard.ranking import rank_key
from benchmark.provenance import provenance
from benchmark.world.ladder import EVALUATION_FOLDER, LADDER_FILE, Ladder, LadderLevel

LADDER_RECORD_VERSION = 1  # of LadderResult's JSON form (the report's ladder.json)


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
        cells: key of each of ``HEADLINE_COLUMNS`` -> value with its 95% scene-bootstrap interval (NaN ends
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
    schema_version: int = LADDER_RECORD_VERSION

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
            "columns": [asdict(c) for c in HEADLINE_COLUMNS],
            "entries": [asdict(e) for e in self.entries],
            "scores": [asdict(s) for s in self.scores],
        })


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
        for path in folder_submissions(folder) if folder.is_dir() else []:
            if lv.level in files.get(path.stem, {}):
                problems.append(Problem("duplicate_entry", f"entry {path.stem!r} has two files on level {lv.level}: "
                                        f"{files[path.stem][lv.level].name} and {path.name} in {folder}"))
            files.setdefault(path.stem, {}).setdefault(lv.level, path)
    if not files:
        raise BenchmarkError(f"no ladder submissions (*.npz, *.pb) in {root}/<level folder>/ for any level folder "
                             f"of {known}")
    problems += [Problem("missing_submission", f"entry {entry_id!r} has no submission on level {lv.level} "
                         f"({lv.name!r}): expected {root / lv.folder / entry_id}.npz")
                 for entry_id, levels in sorted(files.items()) for lv in ladder.levels if lv.level not in levels]
    if problems:
        raise InvalidInputError(f"ladder submissions {root}", problems)
    return files


def _ground_truth(level: LadderLevel, given: GroundTruth | str | os.PathLike[str] | None,
                  workers: int | None) -> tuple[GroundTruth | Path, str]:
    """The level's ground truth and where it came from: ``given``, else all scenes of its evaluation folder."""
    if given is not None:
        return (given, given.source) if isinstance(given, GroundTruth) else (Path(given), os.fspath(given))
    scenes = level.path / f"{EVALUATION_FOLDER}_pb"
    if not scenes.is_dir():
        raise BenchmarkError(f"level folder {level.path} has no {EVALUATION_FOLDER}_pb/ of scenes")
    from benchmark.data.ground_truth import ground_truth_for  # the scene reader is needed only here

    return ground_truth_for(level.path, EVALUATION_FOLDER, workers=workers), str(scenes)


def _problems_of(error: BenchmarkError, where: str) -> list[Problem]:
    """``error`` as one-line problems, each naming what it concerns."""
    if isinstance(error, InvalidInputError):
        return [Problem(p.kind, f"{where}: {error.source}: {p.message}", p.key) for p in error.problems]
    return [Problem("invalid", f"{where}: {error}")]


def _score_level(level: LadderLevel, truth: tuple[GroundTruth | Path, str], files: Mapping[str, Path],
                 config: LeaderboardConfig, cache: ScoreCache | None,
                 workers: int | None) -> tuple[list[ScoredEntry], LevelTruth, list[Problem]]:
    """Every entry's file on one level scored; the level's identity; a problem per reason of each rejected file."""
    entries, rejected, info = score_entries(list(files.values()), truth[0], config, cache, workers)
    problems = [Problem("rejected", f"level {level.level} ({level.folder}): {reason}")
                for r in rejected for reason in r.reasons]
    n_scenes = entries[0].result.subsets["full"].n_scenes if entries else 0
    return entries, LevelTruth(level.level, truth[1], info.n_requests, n_scenes), problems


def score_ladder(ladder: Ladder, submissions_dir: str | os.PathLike[str], *,
                 config: LeaderboardConfig = LeaderboardConfig(),
                 ground_truths: Mapping[str, GroundTruth | str | os.PathLike[str]] | None = None,
                 cache_dir: str | Path | None = DEFAULT_CACHE_DIR, workers: int | None = None) -> LadderResult:
    """Score every entry's submission on every level of ``ladder``, as the leaderboard scores an entry.

    Each level's ground truth is read once; every submission is checked against it (its keys exactly the
    level's requests). Every entry must have a file on every level (see the module docstring). All
    problems of all inputs are reported together, and nothing is returned when there is one.

    Args:
        ladder: from :func:`benchmark.world.ladder.read_ladder`.
        submissions_dir: holds ``<level folder>/<entry>.npz`` for every entry and level.
        config: the scoring settings (resamples and seed of every interval, on each level's own scenes).
        ground_truths: level folder -> a loaded ground truth or a ground-truth file, used instead of all
            scenes of ``<level>/evaluation_pb``.
        cache_dir: the score cache (None: none); workers: processes (None: one per CPU).

    Raises:
        BenchmarkError: no submissions at all.
        InvalidInputError: missing (entry, level) files, ground truths for unknown levels, invalid ground
            truths or submissions; every problem in one error, one line each.
    """
    files = ladder_submissions(ladder, submissions_dir)
    folders = [lv.folder for lv in ladder.levels]
    problems = [Problem("unknown_level", f"ground truth given for {k!r}, which is no level folder of {folders}")
                for k in (ground_truths or {}) if k not in folders]
    cache = ScoreCache(cache_dir) if cache_dir is not None else None
    scored: dict[int, tuple[list[ScoredEntry], LevelTruth]] = {}
    for lv in ladder.levels:
        where = f"ground truth of level {lv.level} ({lv.folder})"
        try:
            truth = _ground_truth(lv, (ground_truths or {}).get(lv.folder), workers)
            entries, level_truth, rejected = _score_level(lv, truth, {e: f[lv.level] for e, f in files.items()},
                                                          config, cache, workers)
        except BenchmarkError as error:
            problems += _problems_of(error, where)
            continue
        problems += rejected
        scored[lv.level] = entries, level_truth
    if problems:
        raise InvalidInputError(f"ladder {ladder.root / LADDER_FILE}", problems)
    return _result(ladder, scored, submissions_dir, config)


def _result(ladder: Ladder, scored: Mapping[int, tuple[list[ScoredEntry], LevelTruth]],
            submissions_dir: str | os.PathLike[str], config: LeaderboardConfig) -> LadderResult:
    """The record: cells of every (entry, level), entries in rank order on the least severe level."""
    cells = {(lv.level, e.path.stem): subset_cells(e.result.subsets["full"], HEADLINE_COLUMNS)
             for lv in ladder.levels for e in scored[lv.level][0]}
    first = ladder.levels[0].level
    order = sorted((e.path.stem for e in scored[first][0]), key=lambda stem: rank_key(cells[first, stem], stem))
    names = {e.path.stem: e.name for e in scored[first][0]}
    scores = []
    for stem in order:
        for lv in ladder.levels:
            entry = next(e for e in scored[lv.level][0] if e.path.stem == stem)
            full = entry.result.subsets["full"]
            scores.append(LadderScore(stem, lv.level, str(entry.path), entry.sha256, full.n, full.n_scenes,
                                      cells[lv.level, stem]))
    return LadderResult(ladder, tuple(scored[lv.level][1] for lv in ladder.levels),
                        tuple(LadderEntry(stem, names[stem]) for stem in order), tuple(scores), str(submissions_dir),
                        config.n_resamples, config.seed)
