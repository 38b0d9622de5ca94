"""The whole pipeline on the embedded benchmark: simulate, train and run every baseline, rank, report.

``bench reproduce`` is one call of :func:`reproduce`. Every step reuses what an earlier run left: the
simulated benchmark in the user cache, matching checkpoints in ``runs_dir`` and the score cache, so a
second run only re-renders the report.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReferenceEntry:
    """One leaderboard entry made by a registered baseline.

    Attributes:
        baseline: registry name.
        file_stem: name of its submission file (``sbteam`` for the transformer, after the 2021 winners'
            architecture it implements).
        team: the submission's ``team`` metadata.
    """

    baseline: str
    file_stem: str
    team: str


REFERENCE_ENTRIES = (
    ReferenceEntry("constant_velocity", "constant_velocity", "shifts-bench"),
    ReferenceEntry("cnn", "cnn", "shifts-bench"),
    ReferenceEntry("vit_transformer", "sbteam", "shifts-bench (SBteam architecture)"),
)


@dataclass(frozen=True)
class ReproduceResult:
    """What :func:`reproduce` made: the benchmark folder, ground truth, submissions, the ranked
    leaderboard (:class:`benchmark.leaderboard.Leaderboard`), the report files and, with a ladder,
    its scores (:class:`benchmark.leaderboard.ladder.LadderResult`)."""

    data_dir: Path
    ground_truth: Path
    submissions: tuple[Path, ...]
    board: object
    report: dict[str, Path]
    ladder: object = None


def reproduce(
    *,
    preset: str = "default",
    root: str | os.PathLike[str] | None = None,
    submissions_dir: str | os.PathLike[str] = "runs/reproduce/submissions",
    report_dir: str | os.PathLike[str] = "reports/default",
    runs_dir: str | os.PathLike[str] = "runs",
    device: str = "cpu",
    epochs: int | None = None,
    seed: int = 0,
    progress: bool = True,
    on_entry: Callable[[ReferenceEntry, object], None] | None = None,
    ladder: bool = False,
    retrain: bool = False,
    raster_cache: str | os.PathLike[str] | None = None,
) -> ReproduceResult:
    """Simulate the benchmark, run every reference baseline on it, rank them and write the report.

    Args:
        preset: simulated benchmark preset (``tiny``, ``small`` or ``default``); on ``tiny`` the
            baselines run their ``tiny`` presets, elsewhere their default presets.
        root: the benchmark folder; default the preset's folder in the user cache.
        submissions_dir: where the eval submissions are written (``<file_stem>.npz``).
        report_dir: where the HTML report and the tables are written.
        runs_dir: training runs and checkpoints (reused when config and data match).
        device: ``cpu`` or ``cuda``.
        epochs: total training epochs of the learned baselines (None: their presets' own).
        seed: run seed of every baseline and of the leaderboard's resampling.
        progress: progress bars for generation and training.
        on_entry: called with each entry and its :class:`baselines.run.RunResult` as it finishes.
        ladder: also simulate the shift-severity ladder (first use), predict every entry on each of
            its levels (``<submissions_dir>/ladder/<level>/<file_stem>.npz``) and add the ladder to
            the report.
        retrain: train even where the shipped reference weights are the run's (see
            :mod:`baselines.reference_weights`); by default they are used instead of training.
        raster_cache: a folder of lossless raster caches for training and prediction (:func:`baselines.run.open_split`).
    """
    from baselines.registry import get_baseline
    from baselines.run import run_baseline
    from benchmark.leaderboard import LeaderboardConfig, leaderboard
    from benchmark.report.writers import write_report
    from benchmark.world.default import default_ground_truth
    from benchmark.world.generate import ensure_benchmark

    data_dir = Path(ensure_benchmark(preset, root=root, progress=progress, ladder=ladder))
    ground_truth = default_ground_truth(preset, "eval", root=data_dir, progress=progress)
    paths = []
    for entry in REFERENCE_ENTRIES:
        out = Path(submissions_dir) / f"{entry.file_stem}.npz"
        spec = get_baseline(entry.baseline)
        # the tiny benchmark holds fewer requests than one batch of the CPU presets
        baseline_preset = "tiny" if preset == "tiny" and "tiny" in spec.presets else None
        log.info("running %s -> %s", entry.baseline, out)
        result = run_baseline(entry.baseline, baseline_preset, data_dir=data_dir,
                              epochs=epochs if spec.trains else None, device=device, out=out, seed=seed,
                              runs_dir=runs_dir, team=entry.team, progress=progress, reference=not retrain,
                              raster_cache=raster_cache)
        if on_entry is not None:
            on_entry(entry, result)
        paths.append(out)
        if ladder:
            _predict_ladder(result.trained, data_dir, Path(submissions_dir) / "ladder", entry, device)
    ladder_result = None
    if ladder:
        from benchmark.leaderboard.ladder import score_ladder
        from benchmark.world.ladder import read_ladder

        ladder_result = score_ladder(read_ladder(data_dir), Path(submissions_dir) / "ladder",
                                     config=LeaderboardConfig(seed=seed))
    board = leaderboard(paths, ground_truth=ground_truth, config=LeaderboardConfig(seed=seed))
    report = write_report(board, report_dir, title=f"Shifts motion prediction: simulated {preset} benchmark",
                          ladder=ladder_result)
    return ReproduceResult(data_dir, ground_truth, tuple(paths), board, report, ladder_result)


def _predict_ladder(trained, data_dir: Path, out_dir: Path, entry: ReferenceEntry, device: str) -> None:  # noqa: ANN001
    """Write ``entry``'s submission of every ladder level of ``data_dir`` under ``out_dir/<level folder>``."""
    from baselines.predict import predict_dataset
    from baselines.run import open_split, write_submission
    from benchmark.world.ladder import read_ladder

    predictor = trained.predictor(device)
    metadata = {"team": entry.team, "method": entry.baseline, "preset": trained.preset}
    for level in read_ladder(data_dir).levels:
        data = open_split(level.path, "evaluation", raster=trained.spec.needs_raster)
        prediction = predict_dataset(predictor, data, metadata=metadata)
        write_submission(prediction, out_dir / level.folder / f"{entry.file_stem}.npz")
