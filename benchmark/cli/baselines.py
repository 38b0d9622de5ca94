"""Commands of the `baselines` room: ``bench list baselines``, ``bench run-baseline``, ``bench train-baseline``,
``bench predict``.

torch and the models are imported inside the commands, so that ``import benchmark.cli`` stays light;
each command first checks that torch is installed (else: exit 2, install ``shifts-bench[torch]``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from benchmark.cli.common import Output, app, check_outputs, list_app, resumable
from benchmark.cli.render import print_whole, stdout_console
from benchmark.optional import require


def _console() -> Console:
    return stdout_console()  # made per command, so that it sees the terminal of the call


def _require_torch(command: str) -> None:
    require("torch", purpose=f"bench {command} (the baselines)")
    # NumPy first, on its own: torch imports it from C code that takes any error, a Ctrl-C included, for a
    # missing NumPy and goes on with it half imported
    import numpy  # noqa: F401

Preset = Annotated[str | None, typer.Option("--preset", "-p", help="Preset name (the baseline's default if omitted).")]
Data = Annotated[Path | None, typer.Option("--data", help="Dataset folder (default: the embedded default benchmark).")]
Device = Annotated[str, typer.Option("--device", help="cpu or cuda (a CUDA GPU torch can use).")]
Seed = Annotated[int, typer.Option("--seed", help="Run seed; ensemble members use seed, seed + 1, ...")]
RunsDir = Annotated[Path, typer.Option("--runs-dir", help="Where training runs keep their checkpoints.")]
RUNS_DIR = Path("runs")
RESUME_HINT = "run the same command again to resume training from the last finished epoch"
Epochs = Annotated[int | None, typer.Option("--epochs", help="Total training epochs (keeps the schedule's shape).")]
Pb = Annotated[bool, typer.Option("--pb", help="Also write the Shifts protobuf submission (same stem, .pb).")]
LoaderWorkers = Annotated[int | None, typer.Option(
    "--loader-workers", help="DataLoader workers per rank drawing the rasters (default: the preset's; a GPU "
    "needs several, docs/training.md). The weights do not depend on it.")]
RasterCacheDir = Annotated[Path | None, typer.Option(
    "--raster-cache", help="Folder for lossless raster caches: each split's rasters are drawn once and read "
    "back in every epoch (about 90 kB per request). The weights do not depend on it.")]


@list_app.command("baselines")
def list_baselines() -> None:
    """Registered baselines with their presets (default first) and descriptions."""
    _require_torch("list baselines")
    from baselines.registry import BASELINES

    table = Table("name", "trains", "presets", "description")
    for name in BASELINES:
        spec = BASELINES.get(name)
        presets = [spec.default_preset] + [p for p in spec.presets if p != spec.default_preset]
        table.add_row(name, "yes" if spec.trains else "no", ", ".join(presets), spec.description)
    _console().print(table)


def _check_device(device: str) -> None:
    """Refuse a device other than cpu and cuda, and cuda where torch sees no GPU (after torch is required)."""
    if device not in ("cpu", "cuda"):
        raise typer.BadParameter(f"--device must be cpu or cuda; got {device!r}")
    import torch

    if device == "cuda" and not torch.cuda.is_available():
        from benchmark.errors import BenchmarkError

        raise BenchmarkError("--device cuda: torch sees no CUDA GPU on this machine (torch.cuda.is_available() is "
                             "False); use --device cpu")


@app.command("run-baseline")
def run_baseline(
    name: Annotated[str, typer.Argument(help="Baseline name (see `bench list baselines`).")],
    preset: Preset = None,
    data: Data = None,
    epochs: Epochs = None,
    device: Device = "cpu",
    out: Annotated[Path | None, typer.Option("--out", help="Submission path, .npz or .pb (default: "
                                             "submissions/NAME.npz).", show_default=False)] = None,
    pb: Pb = False,
    seed: Seed = 0,
    runs_dir: RunsDir = RUNS_DIR,
    team: Annotated[str, typer.Option("--team", help="Team name in the submission metadata.")] = "shifts-bench",
    loader_workers: LoaderWorkers = None,
    raster_cache: RasterCacheDir = None,
) -> None:
    """Train (or reuse a matching checkpoint), predict dev and eval, write the eval submission, score it."""
    console = _console()
    default_out = Path("submissions") / f"{name}.npz"
    out, pb_out, runs_dir = _outputs(out or default_out, default_out, pb, runs_dir)
    _require_torch("run-baseline")
    _check_device(device)
    from baselines.run import run_baseline as run
    from benchmark.report.terminal import splits_table

    with resumable(RESUME_HINT):
        result = run(name, preset, data_dir=data, epochs=epochs, device=device, out=out, pb=pb, seed=seed,
                     runs_dir=runs_dir, team=team, progress=True, loader_workers=loader_workers,
                     raster_cache=raster_cache)
    if result is None:  # the other ranks of a torchrun job: rank 0 reports
        return
    trained = result.trained
    print_whole(console, [splits_table({"dev": result.dev_result, "eval": result.eval_result},
                                       f"{name} ({trained.preset}, seed {trained.seed})")])
    if trained.spec.trains:
        state = "reused the finished checkpoints in" if trained.reused else "trained into"
        console.print(f"{state} {trained.run_dir} ({trained.train_seconds:.1f} s of training)")
    written = " and ".join(str(p) for p in (result.submission_path, pb_out) if p is not None)
    console.print(f"wrote {written} ({result.eval.submission.n} requests)")
    _speed(console, device, result.dev, result.eval)


def _outputs(out: Path | None, default_out: Path | None, pb: bool, runs_dir: Path | None) -> list[Path | None]:
    """The checked submission path, its .pb twin (with --pb) and the runs folder (:func:`check_outputs`)."""
    twin = out.with_suffix(".pb") if pb and out is not None else None
    if pb and out is None:
        from benchmark.errors import BenchmarkError

        raise BenchmarkError("--pb needs --out: it writes the submission beside it, with the suffix .pb")
    return check_outputs(Output(out, "--out", (".npz", ".pb"), default=default_out),
                         Output(twin, "--pb", (".pb",),
                                default=default_out.with_suffix(".pb") if default_out is not None else None),
                         Output(runs_dir, "--runs-dir", folder=True, default=RUNS_DIR))


@app.command("train-baseline")
def train_baseline(
    name: Annotated[str, typer.Argument(help="Baseline name (see `bench list baselines`).")],
    preset: Preset = None,
    data: Data = None,
    epochs: Epochs = None,
    device: Device = "cpu",
    seed: Seed = 0,
    runs_dir: RunsDir = RUNS_DIR,
    loader_workers: LoaderWorkers = None,
    raster_cache: RasterCacheDir = None,
) -> None:
    """Train only; runs under `torchrun --nproc_per_node N -m benchmark train-baseline ...` (docs/training.md).

    An interrupted training resumes from its last finished epoch when the same command runs again.
    """
    console = _console()
    _require_torch("train-baseline")
    _check_device(device)
    from baselines.run import train_baseline as train
    from baselines.distributed import shutdown_distributed
    from baselines.registry import BASELINES

    if not BASELINES.get(name).trains:
        console.print(f"{name} has no weights to train: nothing to do (bench run-baseline {name} predicts with it)",
                      markup=False, soft_wrap=True)
        return
    _, _, runs_dir = _outputs(None, None, False, runs_dir)
    with resumable(RESUME_HINT):
        trained = train(name, preset, data_dir=data, epochs=epochs, device=device, seed=seed, runs_dir=runs_dir,
                        progress=True, loader_workers=loader_workers, raster_cache=raster_cache)
    if shutdown_distributed() != 0:
        return
    from baselines.train import selection_score

    for m, (history, best_epoch) in enumerate(zip(trained.history, trained.best_epochs)):
        best, select_by = history[best_epoch - 1], trained.config.train.select_by  # the epoch best.pt holds
        console.print(f"member {m}: {len(history)} epochs, best epoch {best_epoch} "
                      f"(dev {select_by} {selection_score(best.dev, select_by, best.loss):.3f})")
    console.print(f"checkpoints in {trained.run_dir} ({trained.train_seconds:.1f} s of training)")


@app.command("predict")
def predict(
    name: Annotated[str, typer.Argument(help="Baseline name.")],
    checkpoint: Annotated[Path | None, typer.Option("--checkpoint", help="A best.pt / last.pt file, or a run folder "
                                                    "(learned baselines; constant_velocity takes none).",
                                                    show_default=False)] = None,
    data: Data = None,
    split: Annotated[str, typer.Option("--split", help="The split to predict: a named split (train, dev_in, "
                                       "dev_shifted, dev, eval_in, eval_shifted, eval) or a scene folder's "
                                       "name.")] = "eval",
    out: Annotated[Path | None, typer.Option("--out", help="Write the submission here (.npz or .pb).",
                                             show_default=False)] = None,
    pb: Pb = False,
    device: Device = "cpu",
    batch_size: Annotated[int, typer.Option("--batch-size", min=1, help="Requests per forward pass.")] = 256,
) -> None:
    """Inference only, with a trained checkpoint (constant_velocity needs none); prints metrics and the speed."""
    console = _console()
    out, pb_out, _ = _outputs(out, None, pb, None)
    _require_torch("predict")
    _check_device(device)
    from baselines.run import predict_checkpoint
    from benchmark.report.terminal import splits_table

    result = predict_checkpoint(name, checkpoint, data_dir=data, split=split, out=out, pb=pb, device=device,
                                batch_size=batch_size)
    title = f"{name} from {checkpoint}" if checkpoint is not None else name
    print_whole(console, [splits_table({split: result.result}, title)])
    if result.submission_path is not None:
        written = " and ".join(str(p) for p in (result.submission_path, pb_out) if p is not None)
        console.print(f"wrote {written} ({result.prediction.submission.n} requests)")
    _speed(console, device, result.prediction)


def _speed(console: Console, device: str, *predictions: Any) -> None:
    import torch

    n = sum(p.submission.n for p in predictions)
    seconds = sum(p.seconds for p in predictions)
    where = f"CPU, {torch.get_num_threads()} threads" if device == "cpu" else torch.cuda.get_device_name()
    console.print(f"inference: {n / max(seconds, 1e-9):.1f} requests/s ({n} requests, {seconds:.2f} s, {where})")
