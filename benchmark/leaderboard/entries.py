"""Leaderboard entries: each submission file scored once (through the cache), or rejected with its reasons.

A file that cannot be scored (empty, unreadable, truncated, or failing the checker) is a
:class:`RejectedEntry` listing every reason; it never stops the other files from being scored. The
ranking itself is :mod:`benchmark.leaderboard.ranking`'s.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmark import evaluate as evaluation
from benchmark.errors import BenchmarkError, InvalidInputError
from benchmark.formats import GroundTruth
from benchmark.formats.ground_truth import ground_truth_fingerprint
from benchmark.io import file_sha256
from benchmark.json_values import json_safe
from benchmark.leaderboard.cache import CachedScore, ScoreCache, cache_key
from benchmark.leaderboard.collect import display_name, entry_ids, unique_names
from benchmark.leaderboard.columns import RANKED_METRIC
from benchmark.leaderboard.config import LeaderboardConfig
from benchmark.leaderboard.parallel import parallel_map, resolved_workers
from benchmark.results import EvaluationResult

MAX_REASONS = 20  # problems listed for one rejected submission before the rest are counted


@dataclass(frozen=True, eq=False)
class ScoredEntry:
    """One scored submission.

    Attributes:
        entry_id: unique id within the leaderboard (the file name, or the path when names clash).
        name: display name (team and method from the metadata, else the file stem), control
            characters replaced; still untrusted text that every writer escapes.
        path: the submission file.
        sha256: hex sha256 of the submission file.
        metadata: the submission's own metadata, untrusted.
        result: the submission's evaluation with the leaderboard's settings: every cell's value and
            interval, the breakdowns, and its ``per_request`` table (one row per request in ground-truth
            order, indexed by key) for the curves; its subsets hold no bootstrap replicates.
        replicates: subset -> (n_resamples,) R-AUC cNLL on each of the evaluation's scene resamples (the
            paired comparisons), or None (no resamples).
    """

    entry_id: str
    name: str
    path: Path
    sha256: str
    metadata: Mapping[str, Any]
    result: EvaluationResult
    replicates: Mapping[str, np.ndarray] | None = None


@dataclass(frozen=True)
class RejectedEntry:
    """A submission that could not be scored, and why; it is listed, never ranked.

    Attributes:
        entry_id: unique id within the leaderboard, as a scored entry's (the file name, or the path when
            names clash).
        path: the submission file.
        sha256: hex sha256 of the file, or None when it could not be read.
        reasons: one line per problem; the first names the file or counts the problems by kind. Text
            from the file (request keys) is untrusted: every writer escapes it.
    """

    entry_id: str
    path: Path
    sha256: str | None
    reasons: tuple[str, ...]


class RejectedSubmissionsError(BenchmarkError):
    """Raised when submissions were rejected and nothing can be ranked, or when a strict leaderboard rejects one.

    Attributes:
        rejected: every rejected submission with its reasons, in the order given.
        n_submissions: how many submission files were given.
    """

    def __init__(self, headline: str, rejected: Sequence[RejectedEntry], n_submissions: int) -> None:
        self.rejected = tuple(rejected)
        self.n_submissions = n_submissions
        lines = [headline]
        for entry in self.rejected:
            lines.append(f"  {entry.entry_id}: {entry.reasons[0]}")
            lines += [f"    {reason}" for reason in entry.reasons[1:]]
        super().__init__("\n".join(lines))


@dataclass(frozen=True)
class _Rejection:
    """Why one submission was not scored (what a scoring process sends back instead of a score)."""

    reasons: tuple[str, ...]


@dataclass(frozen=True)
class GroundTruthInfo:
    """What identifies the ground truth every entry was scored against: its file (or source), the sha256 of
    the file (or of its arrays, for one given in memory), its requests and shifted requests."""

    path: str
    sha256: str
    n_requests: int
    n_shifted: int


def score_submission(path: Path, submission_sha256: str, ground_truth: Any, ground_truth_sha256: str,
                     config: LeaderboardConfig, cache: ScoreCache | None) -> CachedScore:
    """Evaluate one submission file, through the cache when one is given.

    Args:
        path: the submission file (``.npz`` or ``.pb``).
        submission_sha256: hex sha256 of that file (part of the cache key).
        ground_truth: a loaded ``GroundTruth``.
        ground_truth_sha256: hex sha256 of the ground-truth file (part of the cache key).
        config: its ``scoring_config()`` is passed to ``evaluate`` and is part of the key.
        cache: where scored entries are kept (runs sharing it score each entry once); None scores
            without caching.

    Raises:
        BenchmarkError: the file cannot be read or checked (an ``InvalidInputError`` lists every problem).
    """
    if cache is None:
        return _evaluate_file(path, ground_truth, config)
    key = cache_key(submission_sha256, ground_truth_sha256, config.scoring_config())
    return cache.get_or_score(key, lambda: _evaluate_file(path, ground_truth, config))


def _evaluate_file(path: Path, ground_truth: Any, config: LeaderboardConfig) -> CachedScore:
    submission = _read_submission(path)
    result = evaluation.evaluate(submission, ground_truth, **config.scoring_config())
    replicates = {name: np.asarray(s.bootstrap.r_auc[RANKED_METRIC].replicates) for name, s in result.subsets.items()
                  if s.bootstrap is not None}
    return CachedScore(result=result.without_replicates(), metadata=json_safe(dict(submission.metadata)),
                       replicates=replicates or None)


def _read_submission(path: Path) -> Any:
    """The checked ``Submission`` of ``path``; a checker that fails on the file's content is reported as its problem."""
    from benchmark.formats import load_submission

    try:
        return load_submission(path)
    except BenchmarkError:
        raise
    except (ValueError, TypeError, IndexError, KeyError, OverflowError) as error:
        # a participant's file that the checker cannot handle is still that file's problem, not the board's
        raise BenchmarkError(f"cannot check submission {path}: the checker failed on its content "
                             f"({type(error).__name__}: {error})") from error


def rejection_reasons(error: BenchmarkError) -> tuple[str, ...]:
    """One line per problem of ``error``, at most MAX_REASONS of them and a count of the rest."""
    if type(error) is InvalidInputError:
        error = InvalidInputError(error.source, error.problems, max_listed=MAX_REASONS)
    lines = tuple(line.strip() for line in str(error).splitlines() if line.strip())
    return lines or (type(error).__name__,)


def _score_or_reject(path: Path, sha: str, ground_truth: Any, ground_truth_sha256: str, config: LeaderboardConfig,
                     cache: ScoreCache | None) -> CachedScore | _Rejection:
    try:
        return score_submission(path, sha, ground_truth, ground_truth_sha256, config, cache)
    except BenchmarkError as error:
        return _Rejection(rejection_reasons(error))


def _score_submissions(paths: Sequence[Path], shas: Sequence[str], ground_truth: Any, ground_truth_sha256: str,
                       config: LeaderboardConfig, cache: ScoreCache | None) -> list[CachedScore | _Rejection]:
    return [_score_or_reject(p, sha, ground_truth, ground_truth_sha256, config, cache)
            for p, sha in zip(paths, shas, strict=True)]


def _hash_or_reject(path: Path) -> tuple[str | None, _Rejection | None]:
    """The file's sha256 (None when it cannot be read), and why it is rejected before it is read, if it is."""
    try:
        sha = file_sha256(path)
    except OSError as error:
        return None, _Rejection((f"cannot read submission {path}: {error.strerror or error}",))
    if path.stat().st_size == 0:
        return sha, _Rejection((f"cannot read submission {path}: the file is empty (0 bytes)",))
    return sha, None


def _ground_truth(given: str | Path | GroundTruth) -> tuple[GroundTruth, GroundTruthInfo]:
    """The ground truth and its identity: a file's sha256, or for one in memory the sha256 of its arrays."""
    from benchmark.formats import load_ground_truth

    if isinstance(given, GroundTruth):
        ground_truth, source, sha = given, given.source, ground_truth_fingerprint(given)
    else:
        if not Path(given).is_file():
            raise BenchmarkError(f"ground truth {str(given)!r} does not exist")
        ground_truth, source, sha = load_ground_truth(given), str(given), file_sha256(given)
    return ground_truth, GroundTruthInfo(source, sha, int(ground_truth.n), int(np.sum(ground_truth.is_ood)))


def score_entries(paths: Sequence[Path], ground_truth: str | Path | GroundTruth, config: LeaderboardConfig,
                  cache: ScoreCache | None, workers: int | None = None
                  ) -> tuple[list[ScoredEntry], list[RejectedEntry], GroundTruthInfo]:
    """Load the ground truth once and score every submission file (each once, cached), in ``workers`` processes.

    Cached entries are read here; the others are split evenly over the processes, one job each. A file
    that is empty, unreadable, or fails the checker is rejected with every reason; the others are
    scored all the same.

    Args:
        paths: the submission files.
        ground_truth: a ground-truth file, or one in memory (keyed in the cache by its arrays).
        config, cache, workers: the scoring settings, the cache (None: none), processes (None: one per CPU).

    Returns:
        The scored entries and the rejected ones, each in the order of ``paths``, and the ground truth's
        identity.

    Raises:
        BenchmarkError: the ground truth is missing or invalid (nothing can be scored).
    """
    ground_truth, info = _ground_truth(ground_truth)
    gt_sha = info.sha256
    hashed = [_hash_or_reject(p) for p in paths]
    shas = [sha for sha, _ in hashed]
    scores: list[CachedScore | _Rejection | None] = [early for _, early in hashed]
    if cache is not None:  # hits are read here: a job pickles the whole ground truth to its process
        for i, sha in enumerate(shas):
            if scores[i] is None:
                scores[i] = cache.get(cache_key(sha, gt_sha, config.scoring_config()))
    missing = [i for i, score in enumerate(scores) if score is None]
    chunks = [missing[k::resolved_workers(workers)] for k in range(min(resolved_workers(workers), len(missing)))]
    jobs = [([paths[i] for i in chunk], [shas[i] for i in chunk], ground_truth, gt_sha, config, cache)
            for chunk in chunks]  # one job per process, so that the ground truth is sent once to each
    for chunk, scored in zip(chunks, parallel_map(_score_submissions, jobs, workers), strict=True):
        for i, score in zip(chunk, scored, strict=True):
            scores[i] = score
    entries, rejected = [], []
    ids = entry_ids(paths)
    names = dict(zip(ids, unique_names([display_name(s.metadata, p) if isinstance(s, CachedScore) else ""
                                        for s, p in zip(scores, paths, strict=True)], ids), strict=True))
    for entry_id, path, sha, score in zip(ids, paths, shas, scores, strict=True):
        if isinstance(score, _Rejection):
            rejected.append(RejectedEntry(entry_id, path, sha, score.reasons))
            continue
        entries.append(ScoredEntry(entry_id, names[entry_id], path, sha, score.metadata, score.result,
                                   score.replicates))
    return entries, rejected, info
