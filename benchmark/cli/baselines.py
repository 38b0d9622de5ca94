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

from benchmark.cli.common import app, list_app
from benchmark.cli.render import print_whole, stdout_console
from benchmark.optional import require


def _console() -> Console:
    return stdout_console()  # made per command, so that it sees the terminal of the call


def _require_torch(command: str) -> None:
    require("torch", purpose=f"bench {command} (the baselines)")

Preset = Annotated[str | None, typer.Option("--preset", "-p", help="Preset name (the baseline's default if omitted).")]
Data = Annotated[Path | None, typer.Option("--data", help="Dataset folder (default: the embedded default benchmark).")]
Device = Annotated[str, typer.Option("--device", help="cpu or cuda.")]
Seed = Annotated[int, typer.Option("--seed", help="Run seed; ensemble members use seed, seed + 1, ...")]
RunsDir = Annotated[Path, typer.Option("--runs-dir", help="Where training runs keep their checkpoints.")]
Epochs = Annotated[int | None, typer.Option("--epochs", help="Total training epochs (keeps the schedule's shape).")]
Pb = Annotated[bool, typer.Option("--pb", help="Also write the Shifts protobuf submission (same stem, .pb).")]
LoaderWorkers = Annotated[int | None, typer.Option(
    "--loader-workers", help="DataLoader workers per rank drawing the rasters (default: the preset's; a GPU "
    "needs several, docs/training.md). The weights do not depend on it.")]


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
    if device not in ("cpu", "cuda"):
        raise typer.BadParameter(f"--device must be cpu or cuda; got {device!r}")


@app.command("run-baseline")
def run_baseline(
    name: Annotated[str, typer.Argument(help="Baseline name (see `bench list baselines`).")],
    preset: Preset = None,
    data: Data = None,
    epochs: Epochs = None,
    device: Device = "cpu",
    out: Annotated[Path | None, typer.Option("--out", help="Submission path (default: submissions/NAME.npz).")] = None,
    pb: Pb = False,
    seed: Seed = 0,
    runs_dir: RunsDir = Path("runs"),
    team: Annotated[str, typer.Option("--team", help="Team name in the submission metadata.")] = "shifts-bench",
    loader_workers: LoaderWorkers = None,
) -> None:
    """Train (or reuse a matching checkpoint), predict dev and eval, write the eval submission, score it."""
    console = _console()
    _check_device(device)
    _require_torch("run-baseline")
    from baselines.run import run_baseline as run
    from benchmark.report.terminal import splits_table

    out = out or Path("submissions") / f"{name}.npz"
    result = run(name, preset, data_dir=data, epochs=epochs, device=device, out=out, pb=pb, seed=seed,
                 runs_dir=runs_dir, team=team, progress=True, loader_workers=loader_workers)
    if result is None:  # the other ranks of a torchrun job: rank 0 reports
        return
    trained = result.trained
    print_whole(console, [splits_table({"dev": result.dev_result, "eval": result.eval_result},
                                       f"{name} ({trained.preset}, seed {trained.seed})")])
    if trained.spec.trains:
        state = "reused the finished checkpoints in" if trained.reused else "trained into"
        console.print(f"{state} {trained.run_dir} ({trained.train_seconds:.1f} s of training)")
    console.print(f"wrote {result.submission_path} ({result.eval.submission.n} requests)")
    _speed(console, device, result.dev, result.eval)


@app.command("train-baseline")
def train_baseline(
    name: Annotated[str, typer.Argument(help="Baseline name (see `bench list baselines`).")],
    preset: Preset = None,
    data: Data = None,
    epochs: Epochs = None,
    device: Device = "cpu",
    seed: Seed = 0,
    runs_dir: RunsDir = Path("runs"),
    loader_workers: LoaderWorkers = None,
) -> None:
    """Train only; runs under `torchrun --nproc_per_node N -m benchmark train-baseline ...` (docs/training.md)."""
    console = _console()
    _check_device(device)
    _require_torch("train-baseline")
    from baselines.run import train_baseline as train
    from baselines.distributed import shutdown_distributed

    trained = train(name, preset, data_dir=data, epochs=epochs, device=device, seed=seed, runs_dir=runs_dir,
                    progress=True, loader_workers=loader_workers)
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
    checkpoint: Annotated[Path, typer.Option("--checkpoint", help="A best.pt / last.pt file, or a run folder.")],
    data: Data = None,
    split: Annotated[str, typer.Option("--split", help="train, dev or eval.")] = "eval",
    out: Annotated[Path | None, typer.Option("--out", help="Write the submission here (.npz).")] = None,
    pb: Pb = False,
    device: Device = "cpu",
    batch_size: Annotated[int, typer.Option("--batch-size")] = 256,
) -> None:
    """Inference only with a trained checkpoint; prints metrics and the speed."""
    console = _console()
    _check_device(device)
    _require_torch("predict")
    from baselines.run import predict_checkpoint
    from benchmark.report.terminal import splits_table

    result = predict_checkpoint(name, checkpoint, data_dir=data, split=split, out=out, pb=pb, device=device,
                                batch_size=batch_size)
    print_whole(console, [splits_table({split: result.result}, f"{name} from {checkpoint}")])
    if result.submission_path is not None:
        console.print(f"wrote {result.submission_path} ({result.prediction.submission.n} requests)")
    _speed(console, device, result.prediction)


def _speed(console: Console, device: str, *predictions: Any) -> None:
    import torch

    n = sum(p.submission.n for p in predictions)
    seconds = sum(p.seconds for p in predictions)
    where = f"CPU, {torch.get_num_threads()} threads" if device == "cpu" else "GPU"
    console.print(f"inference: {n / max(seconds, 1e-9):.1f} requests/s ({n} requests, {seconds:.2f} s, {where})")
