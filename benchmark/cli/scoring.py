"""``bench evaluate``, ``bench validate``, ``bench convert``.

Each command parses its options, calls one library function and renders the result. Invalid input
raises from the library; the commands print it as ``error: ...`` (long lines unwrapped, so that one
problem stays one line) and exit with 2, as :func:`benchmark.cli.main` does for other commands.
"""

from __future__ import annotations

import enum
from pathlib import Path

import typer

from benchmark.cli.common import (
    DEFAULT_WORKERS,
    EXIT_INVALID_INPUT,
    Output,
    app,
    check_outputs,
    err_console,
    renamed,
    resolve_ground_truth,
)
from benchmark.cli.render import print_whole, stdout_console
from benchmark.errors import BenchmarkError, InvalidInputError

MAX_LISTED = 1000  # problems printed in full before the report summarises the rest (counts stay exact)


class Normalization(str, enum.Enum):
    """Opt-in rules for weights that are not probabilities."""

    sum = "sum"
    softmax = "softmax"


class Kind(str, enum.Enum):
    """What a file to convert holds."""

    auto = "auto"
    submission = "submission"
    ground_truth = "ground_truth"


def _fail(error: BenchmarkError) -> None:
    """Print ``error: ...`` (every problem up to MAX_LISTED, one line each) and exit with 2."""
    if type(error) is InvalidInputError:
        error = InvalidInputError(error.source, error.problems, max_listed=MAX_LISTED)
    err_console.print(f"error: {error}", markup=False, soft_wrap=True)
    raise typer.Exit(EXIT_INVALID_INPUT)


def _say(message: str, *, to_stderr: bool = False) -> None:
    (err_console if to_stderr else stdout_console()).print(message, markup=False, soft_wrap=True)


@app.command()
def validate(
    file: Path = typer.Argument(..., help="Submission file (.npz or .pb)."),
    ground_truth: Path | None = typer.Option(
        None, "--ground-truth", "-g", help="Ground truth (.npz or .pb); default: the embedded benchmark's eval split."
    ),
    normalize_weights: Normalization | None = typer.Option(
        None, "--normalize-weights", help="Opt in to normalising weights (sum or softmax); default: as submitted."
    ),
) -> None:
    """Check a submission against ground truth; print "ok: N requests, K modes" or every problem."""
    from benchmark.formats import load_ground_truth, validate_submission

    try:
        gt = load_ground_truth(resolve_ground_truth(ground_truth))
        report = validate_submission(file, gt, normalize_weights=normalize_weights.value if normalize_weights else None)
    except BenchmarkError as error:
        _fail(error)
    for warning in report.warnings:
        _say(f"warning: {warning.message}", to_stderr=True)
    if not report.ok:
        _fail(report.error())
    _say(report.summary())


@app.command()
def convert(
    src: Path = typer.Argument(..., help="File to read (.npz or .pb)."),
    dst: Path = typer.Argument(..., help="File to write (.npz or .pb); written atomically."),
    kind: Kind = typer.Option(Kind.auto, "--kind", help="What SRC holds; auto tells by its content."),
) -> None:
    """Convert a submission or ground truth between .npz and the Shifts .pb format."""
    from benchmark.formats import convert as convert_file

    try:
        out, = check_outputs(Output(dst, "DST", (".npz", ".pb")))
        report = convert_file(src, out, kind=kind.value)
    except BenchmarkError as error:
        _fail(error)
    for what in report.dropped:
        _say(f"note: {what} dropped: the {out.suffix.lower()} format has no place for it", to_stderr=True)
    _say(f"wrote {out} ({report.kind.replace('_', ' ')}, {report.n} requests)")


@app.command()
def evaluate(
    submission: Path = typer.Argument(..., help="Submission file (.npz or .pb)."),
    ground_truth: Path | None = typer.Option(
        None, "--ground-truth", "-g", help="Ground truth (.npz or .pb); default: the embedded benchmark's eval split."
    ),
    json_out: Path | None = typer.Option(None, "--json", help="Write the result as JSON here."),
    per_request: Path | None = typer.Option(
        None, "--per-request", help="Write per-request metrics (.parquet or .csv)."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the bootstrap resampling."),
    resamples: int = typer.Option(1000, "--resamples", min=0, help="Scene bootstrap resamples (0: no intervals)."),
    workers: int = typer.Option(
        DEFAULT_WORKERS, "--workers", min=1, help="Threads for scoring; results do not depend on it."
    ),
    normalize_weights: Normalization | None = typer.Option(
        None, "--normalize-weights", help="Opt in to normalising weights (sum or softmax); default: as submitted."
    ),
    wide: bool = typer.Option(
        False, "--wide", help="Print every metric with its R-AUC and F1-AUC, then the extensions (Waymo miss rate and "
        "mAP, calibration, energy score, OOD PR-AUC); the JSON always has them all."
    ),
    n_resamples: int | None = typer.Option(None, "--n-resamples", min=0, hidden=True),  # as leaderboard's old name
) -> None:
    """Score a submission: aggregates for full / in-distribution / shifted with 95% intervals.

    The table printed is compact (R-AUC cNLL, cNLL, minADE, minFDE by subset); --wide prints every metric.
    """
    from benchmark.evaluate import check_output_path, evaluate_files

    try:
        json_out, per_request = check_outputs(Output(json_out, "--json", (".json",)),
                                              Output(per_request, "--per-request", (".parquet", ".csv")))
        if per_request is not None:
            check_output_path(per_request, (".parquet", ".csv"))  # and pyarrow for .parquet
        result = evaluate_files(
            submission,
            resolve_ground_truth(ground_truth),
            normalize_weights=normalize_weights.value if normalize_weights else None,
            n_resamples=renamed(resamples, n_resamples),
            seed=seed,
            workers=workers,
        )
    except BenchmarkError as error:
        _fail(error)
    for warning in result.warnings:
        _say(f"warning: {warning}", to_stderr=True)
    try:
        if json_out is not None:
            result.save_json(json_out)
        if per_request is not None:
            result.save_per_request(per_request)
    except BenchmarkError as error:
        _fail(error)
    from benchmark.report.terminal import evaluation_caption, evaluation_table, extension_table

    console = stdout_console()
    console.print(f"{result.submission_source} vs {result.ground_truth_source}", markup=False, soft_wrap=True)
    print_whole(console, [evaluation_table(result, wide), extension_table(result)] if wide
                else [evaluation_table(result)])
    console.print(evaluation_caption(result, wide), markup=False)
