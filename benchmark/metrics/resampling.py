"""Scene resamples: drawing them, and scoring means and multiplicity statistics on every one of them.

A resample draws the G scenes uniformly with replacement (resample j: ``rng.integers(0, G, size=G)``, the
j-th such call on the generator) and keeps every request of a drawn scene, as many times as the scene
was drawn; the same seed gives the same resamples to every statistic computed from it. Statistics are
computed from the scene counts without building the duplicated arrays (:mod:`benchmark.metrics.bootstrap`,
:mod:`benchmark.metrics.multiplicity`).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from benchmark.metrics._blas import add_product
from benchmark.metrics._checks import MetricInputError, as_finite_vector, as_vector
from benchmark.metrics.multiplicity import CountScores, CountsLayout, Workspace, counts_layout, score_many

_BATCH_ELEMENTS = 1 << 21  # resamples x scenes per count matrix: bounds memory at about 16 MB


def scene_codes(groups: np.ndarray) -> tuple[np.ndarray, int]:
    """Integer scene codes 0 .. G - 1 (in sorted order of the ids) for (N,) scene ids of any dtype."""
    ids = as_vector(groups, "groups")
    if ids.shape[0] == 0:
        raise MetricInputError("groups must name the scene of at least one request; got N = 0")
    uniques, codes = np.unique(ids, return_inverse=True)
    return codes.reshape(-1).astype(np.intp), int(uniques.shape[0])


def iter_resample_counts(n_scenes: int, n_resamples: int, rng: np.random.Generator) -> Iterator[np.ndarray]:
    """Yields (B, G) int64 arrays: how often each scene is drawn in each resample, in batches.

    Resample j draws ``rng.integers(0, G, size=G)``; a batch holds at most ``2**21 // G`` resamples.
    """
    for counts in _reused_resample_counts(n_scenes, n_resamples, rng):
        yield counts.copy()


def _reused_resample_counts(n_scenes: int, n_resamples: int, rng: np.random.Generator) -> Iterator[np.ndarray]:
    """:func:`iter_resample_counts` filling one buffer again and again: each batch is valid until the next.

    A fresh array of many megabytes costs more in page faults (transparent huge pages are zeroed on first
    touch) than drawing the resamples does.
    """
    batch = max(1, _BATCH_ELEMENTS // n_scenes)
    buffer = np.empty((min(batch, n_resamples), n_scenes), dtype=np.int64)
    for first in range(0, n_resamples, batch):
        counts = buffer[:min(batch, n_resamples - first)]
        for row in counts:
            row[:] = np.bincount(rng.integers(0, n_scenes, size=n_scenes), minlength=n_scenes)
        yield counts


def scene_resampled_scores(
    groups: np.ndarray,
    uncertainty: np.ndarray,
    *,
    errors: Sequence[np.ndarray] = (),
    is_ood: np.ndarray | None = None,
    f_errors: np.ndarray | None = None,
    f_threshold: float = 1.0,
    f_beta: float = 1.0,
    n_resamples: int = 1000,
    seed: int | np.random.Generator = 0,
    workers: int = 1,
) -> CountScores:
    """The statistics of :func:`~benchmark.metrics.multiplicity.counts_layout` on every scene resample.

    The resamples, and so the R-AUC replicates, are those of :func:`~benchmark.metrics.scene_bootstrap`
    and :func:`~benchmark.metrics.paired_bootstrap` with the same groups and seed, bit for bit.

    Args:
        groups: (N,) scene id or group code of each request.
        uncertainty: (N,) U.
        errors, is_ood, f_errors, f_threshold, f_beta: what to compute (see ``counts_layout``).
        n_resamples: number of scene resamples.
        seed: an integer seed or a ``numpy.random.Generator`` (consumed).
        workers: threads sharing the resamples; the result does not depend on it.

    Returns:
        :class:`~benchmark.metrics.multiplicity.CountScores` with (m, n_resamples) R-AUCs and
        (n_resamples,) ROC-AUCs and F-beta AUCs (None where not asked for).
    """
    spec = {"uncertainty": uncertainty, "errors": errors, "is_ood": is_ood, "f_errors": f_errors,
            "f_threshold": f_threshold, "f_beta": f_beta}
    return scene_resampled_scores_of(groups, [spec], n_resamples=n_resamples, seed=seed, workers=workers)[0]


def scene_resampled_scores_of(
    groups: np.ndarray,
    specs: Sequence[Mapping[str, Any]],
    *,
    n_resamples: int = 1000,
    seed: int | np.random.Generator = 0,
    workers: int = 1,
) -> list[CountScores]:
    """:func:`scene_resampled_scores` of several sets of statistics on the same resamples, drawn once.

    Args:
        groups: (N,) scene id or group code of each request, shared by every set.
        specs: per set, the keyword arguments of :func:`scene_resampled_scores` that say what to compute
            (``uncertainty``, and any of ``errors``, ``is_ood``, ``f_errors``, ``f_threshold``, ``f_beta``),
            e.g. one set per submission scored on the same requests.
        n_resamples, seed, workers: as :func:`scene_resampled_scores`.

    Returns:
        One :class:`~benchmark.metrics.multiplicity.CountScores` per set, each equal to what
        :func:`scene_resampled_scores` gives for it alone.
    """
    codes, n_scenes = scene_codes(groups)
    n = codes.shape[0]
    layouts = []
    for spec in specs:
        options = dict(spec)
        u = as_finite_vector(options.pop("uncertainty"), "uncertainty", n)
        layouts.append(counts_layout(u, codes, n_scenes, **options))
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(int(seed))
    return replicates(codes, n_scenes, rng, n_resamples, [], layouts, workers)[1]


def replicates(
    codes: np.ndarray,
    n_scenes: int,
    rng: np.random.Generator,
    n_resamples: int,
    mean_values: Sequence[np.ndarray],
    layouts: Sequence[CountsLayout],
    workers: int,
) -> tuple[np.ndarray, list[CountScores]]:
    """Statistics on every resample: (len(mean_values), n_resamples) means, and per layout its scores.

    A mean is one product of the counts with the scene sums per batch of resamples (in BLAS calls small
    enough to stay on this thread, :mod:`benchmark.metrics._blas`); the layouts' statistics are scored
    at most the smallest :attr:`~benchmark.metrics.multiplicity.CountsLayout.batch` resamples at a time,
    split over ``workers`` threads (each with its own scratch memory); the result does not depend on
    ``workers``.
    """

    def per_scene(values: Sequence[np.ndarray]) -> np.ndarray:  # (G, len(values)) sums over each scene
        return np.column_stack([np.bincount(codes, weights=v, minlength=n_scenes) for v in values])

    scene_size = np.bincount(codes, minlength=n_scenes).astype(np.float64)
    scene_sums = np.column_stack([per_scene(mean_values), scene_size]) if mean_values else scene_size[:, None]
    mean_reps = np.empty((len(mean_values), n_resamples))
    outputs = [_Scores(layout, n_resamples) for layout in layouts]
    most = min((layout.batch for layout in layouts), default=1)
    local = threading.local()

    def score(counts: np.ndarray) -> list[CountScores]:
        if not hasattr(local, "workspace"):
            local.workspace = Workspace()
        return score_many(layouts, counts, local.workspace)

    weights = None  # float64 copy of a batch of counts, its memory reused (fresh big arrays cost page faults)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        done = 0
        for counts in _reused_resample_counts(n_scenes, n_resamples, rng):  # each batch used up at once
            stop = done + counts.shape[0]
            if mean_values:
                if weights is None:
                    weights = np.empty(counts.shape)
                batch = weights[:counts.shape[0]]
                np.copyto(batch, counts)
                sums = add_product(batch, scene_sums, np.zeros((batch.shape[0], scene_sums.shape[1])))  # (B, m + 1)
                mean_reps[:, done:stop] = (sums[:, :-1] / sums[:, -1:]).T
            if layouts:
                step = -(-counts.shape[0] // -(-counts.shape[0] // most))  # parts of about equal size
                firsts = range(0, counts.shape[0], step)
                parts = [counts[i:i + step] for i in firsts]
                scored = pool.map(score, parts) if workers > 1 and len(parts) > 1 else map(score, parts)
                for i, per_layout in zip(firsts, scored, strict=True):
                    for out, part in zip(outputs, per_layout, strict=True):
                        out.put(done + i, part)
            done = stop
    mean_reps.flags.writeable = False
    return mean_reps, [out.result() for out in outputs]


class _Scores:
    """The scores of one layout for ``n_resamples`` resamples, filled in batches."""

    def __init__(self, layout: CountsLayout, n_resamples: int) -> None:
        self.layout = layout
        self.r_auc = np.empty((layout.n_errors, n_resamples))
        self.roc_auc = np.empty(n_resamples) if layout.roc else None
        self.f_auc = np.empty(n_resamples) if layout.accepted_runs is not None else None

    def put(self, first: int, part: CountScores) -> None:
        stop = first + part.r_auc.shape[1]
        self.r_auc[:, first:stop] = part.r_auc
        if self.roc_auc is not None:
            self.roc_auc[first:stop] = part.roc_auc
        if self.f_auc is not None:
            self.f_auc[first:stop] = part.f_auc

    def result(self) -> CountScores:
        for arr in (self.r_auc, self.roc_auc, self.f_auc):
            if arr is not None:
                arr.flags.writeable = False
        return CountScores(self.r_auc, self.roc_auc, self.f_auc)


