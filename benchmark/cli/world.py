"""Commands of the `world` room: ``bench data generate`` and ``bench data stats``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from benchmark.cli import data_app

_console = Console(highlight=False)


@data_app.command("generate")
def generate_command(
    preset: str = typer.Option("default", help="tiny (tests), small (CI) or default (leaderboard)."),
    out: Optional[Path] = typer.Option(None, help="Output folder; default ~/.cache/shifts-bench/<preset>-v<version>."),
    seed: int = typer.Option(0, help="Global seed; the same seed gives byte-identical scenes."),
    workers: Optional[int] = typer.Option(None, help="Simulation processes; default the number of cores."),
    progress: bool = typer.Option(True, help="Show progress bars."),
) -> None:
    """Simulate the benchmark with SUMO (resumable: rerun after an interruption to continue)."""
    from benchmark.world.generate import generate
    from benchmark.world.progress import rich_progress

    if progress:
        with rich_progress() as report:
            root = generate(preset, out, seed=seed, workers=workers, progress=report)
    else:
        root = generate(preset, out, seed=seed, workers=workers)
    manifest = json.loads((root / "manifest.json").read_text(encoding="utf-8"))
    table = Table(title=f"{root} (preset {preset}, seed {seed})")
    for col in ("split", "scenes", "requests", "rejected windows"):
        table.add_column(col, justify="right" if col != "split" else "left")
    for split, c in manifest["splits"].items():
        rej = ", ".join(f"{k} {v}" for k, v in manifest["rejections"][split].items()) or "-"
        table.add_row(split, str(c["scenes"]), str(c["requests"]), rej)
    _console.print(table)
    t = manifest["timings"]
    _console.print(
        f"{t['wall_s']} s wall on {t['workers']} workers; {t['scenes_per_core_s']} scenes/s per core", markup=False
    )


@data_app.command("stats")
def stats_command(
    root: Path = typer.Argument(..., help="A dataset folder (generated or a Shifts download)."),
    csv: Optional[Path] = typer.Option(None, help="Also write the table as CSV here."),
) -> None:
    """Per split and track: requests, speeds, accelerations, tag shares, agents, constant-velocity ADE."""
    from benchmark.world.stats import dataset_stats

    frame = dataset_stats(root)
    if csv is not None:
        from benchmark.io import atomic_path

        with atomic_path(csv) as tmp:
            frame.to_csv(tmp, index=False)
    # a plain fixed-width table: 18 columns do not fit a rich table in a terminal
    _console.print(frame.to_string(index=False, float_format=lambda v: f"{v:.3g}"), markup=False, soft_wrap=True)
