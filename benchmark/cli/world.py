"""Commands of the `world` room: ``bench data generate`` and ``bench data stats``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from benchmark.cli.common import Output, check_outputs, data_app, resumable
from benchmark.cli.render import print_whole, stdout_console


@data_app.command("generate")
def generate_command(
    preset: str = typer.Option("default", help="tiny (tests), small (CI), default (leaderboard) or large (paper-size "
                               "training; on a cluster)."),
    out: Optional[Path] = typer.Option(None, help="Output folder; default ~/.cache/shifts-bench/<preset>-v<version>."),
    seed: int = typer.Option(0, help="Global seed; the same seed gives byte-identical scenes."),
    workers: Optional[int] = typer.Option(None, min=1, help="Simulation processes; default the number of cores."),
    progress: bool = typer.Option(True, help="Show progress bars."),
    ladder: bool = typer.Option(False, help="Also write the shift-severity ladder under OUT/ladder (docs/world.md)."),
    cluster: Optional[str] = typer.Option(
        None, help="Run the simulations on a running Dask cluster: its scheduler's address (tcp://HOST:8786), a "
        "scheduler file, or 'auto' for Dask's configured one (DASK_SCHEDULER_ADDRESS). OUT must be on storage every "
        "worker sees at the same path. Same bytes as a local generation."),
) -> None:
    """Simulate the benchmark with SUMO (resumable: rerun after an interruption to continue).

    Needs the sim extra of shifts-bench, and the cluster extra for --cluster (a missing one is named with
    its pip command).
    """
    from benchmark.optional import require

    if cluster is None:
        require("sim", purpose="bench data generate (the SUMO simulation)")
    else:
        require("sim", "cluster", purpose="bench data generate --cluster (SUMO on a Dask cluster)")
    from benchmark.world.generate import default_root, generate
    from benchmark.world.presets import preset as get_preset
    from benchmark.world.progress import rich_progress

    default = default_root(get_preset(preset).name)
    out, = check_outputs(Output(out or default, "--out", folder=True, default=default))
    with resumable():
        if progress:
            with rich_progress() as report:
                root = generate(preset, out, seed=seed, workers=workers, progress=report, ladder=ladder,
                                cluster=cluster)
        else:
            root = generate(preset, out, seed=seed, workers=workers, ladder=ladder, cluster=cluster)
    manifest = json.loads((root / "manifest.json").read_text(encoding="utf-8"))
    table = Table(title=f"{root} (preset {preset}, seed {seed})")
    for col in ("split", "scenes", "requests", "rejected windows"):
        table.add_column(col, justify="right" if col != "split" else "left")
    for split, c in manifest["splits"].items():
        rej = ", ".join(f"{k} {v}" for k, v in manifest["rejections"][split].items()) or "-"
        table.add_row(split, str(c["scenes"]), str(c["requests"]), rej)
    for folder, c in manifest.get("ladder", {}).get("levels", {}).items():
        rej = ", ".join(f"{k} {v}" for k, v in manifest["ladder"]["rejections"][folder].items()) or "-"
        table.add_row(f"ladder {folder}", str(c["scenes"]), str(c["requests"]), rej)
    console = stdout_console()
    print_whole(console, [table])
    t = manifest["timings"]
    console.print(
        f"{t['wall_s']} s wall on {t['workers']} workers; {t['scenes_per_core_s']} scenes/s per core", markup=False
    )


@data_app.command("stats")
def stats_command(
    root: Path = typer.Argument(..., help="A dataset folder (generated or a Shifts download)."),
    csv: Optional[Path] = typer.Option(None, help="Also write the table as CSV here."),
) -> None:
    """Per split and track: requests, speeds, accelerations, tag shares, agents, constant-velocity ADE.

    For a generated folder also what each city is made of: layout families, junction controls, lanes,
    widths and speed limits of its districts, weighted by requests.
    """
    from benchmark.world.stats import dataset_stats, district_stats

    csv, = check_outputs(Output(csv, "--csv", (".csv",)))
    frame = dataset_stats(root)
    manifest_file = root / "manifest.json"
    listed = manifest_file.exists() and "districts" in json.loads(manifest_file.read_text(encoding="utf-8"))
    made_of = district_stats(root) if listed else None
    if csv is not None:
        from benchmark.io import atomic_path

        with atomic_path(csv) as tmp:
            frame.to_csv(tmp, index=False)
    # a plain fixed-width table: 18 columns do not fit a rich table in a terminal
    console = stdout_console()
    console.print(frame.to_string(index=False, float_format=lambda v: f"{v:.3g}"), markup=False, soft_wrap=True)
    if made_of is not None:
        shares = made_of.drop(columns=[c for c in made_of.columns if c.endswith(("_min", "_max"))])
        console.print("\nwhat each city is made of (shares of requests; means weighted by requests):", markup=False)
        console.print(shares.to_string(index=False, float_format=lambda v: f"{v:.2f}"), markup=False, soft_wrap=True)
