"""Commands of the `data` room: ``bench data info``, ``bench data render``, ``bench data ground-truth``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from benchmark.cli.common import Output, check_outputs, data_app, renamed
from benchmark.cli.render import print_whole, stdout_console
from benchmark.errors import BenchmarkError

DirArg = Annotated[Path, typer.Argument(help="dataset folder holding <split>_pb/ and <split>_tags.txt")]
SkipOpt = Annotated[bool, typer.Option("--skip-invalid", help="leave out unusable scenes/requests and count them")]
WorkersOpt = Annotated[Optional[int], typer.Option("--workers", help="processes for indexing (default: one per CPU)")]


def _skipped(skipped: dict[str, int]) -> str:
    return ", ".join(f"{k}: {v}" for k, v in skipped.items()) or "-"


@data_app.command("info")
def info(root: DirArg, skip_invalid: SkipOpt = False, workers: WorkersOpt = None) -> None:
    """Scenes and valid requests per folder, per canonical split and per tag."""
    from benchmark.data.summary import summarize

    s = summarize(root, skip_invalid=skip_invalid, workers=workers)
    console = stdout_console()
    tables = []
    table = Table(title=f"{root}: folders")
    for col in ("folder", "scenes", "usable", "requests", "skipped"):
        table.add_column(col, justify="left" if col in ("folder", "skipped") else "right")
    for f in s.folders:
        table.add_row(f.folder, str(f.scenes), str(f.usable_scenes), str(f.requests), _skipped(f.skipped))
    tables.append(table)
    table = Table(title="canonical splits")
    for col in ("split", "scenes", "requests", "shifted requests"):
        table.add_column(col, justify="left" if col == "split" else "right")
    for r in s.splits:
        shifted = "unknown" if r.ood_requests is None else str(r.ood_requests)  # a folder without partition tags
        table.add_row(r.split, str(r.scenes), str(r.requests), shifted)
    tables.append(table)
    table = Table(title="scene tags (all folders)")
    for col in ("tag", "value", "scenes", "requests"):
        table.add_column(col, justify="left" if col in ("tag", "value") else "right")
    for tag, values in s.scene_tags.items():
        for value, (scenes, requests) in values.items():
            table.add_row(tag, value, str(scenes), str(requests))
    tables.append(table)
    table = Table(title="trajectory tags (all folders)")
    table.add_column("tag")
    table.add_column("requests", justify="right")
    for tag, n in s.trajectory_tags.items():
        table.add_row(tag, str(n))
    tables.append(table)
    print_whole(console, tables)
    skipped = sum(sum(f.skipped.values()) for f in s.folders)
    if skipped:
        console.print(f"skipped: {skipped} ({', '.join(f'{f.folder}: {_skipped(f.skipped)}' for f in s.folders)})")


@data_app.command("render")
def render(
    root: DirArg,
    scene: Annotated[str, typer.Option("--scene", help="scene id")],
    out: Annotated[Optional[Path], typer.Option("--out", help="PNG picture to write")] = None,
    raw: Annotated[Optional[Path], typer.Option("--raw", help=".npy file for the raw (C, H, W) float32 raster")] = None,
    track: Annotated[Optional[int], typer.Option("--track", help="vehicle track id (default: first valid one)")] = None,
    split: Annotated[Optional[str], typer.Option("--split", help="split or folder to look in (default: all)")] = None,
    size: Annotated[int, typer.Option("--size", help="raster height and width in pixels")] = 128,
    resolution: Annotated[float, typer.Option("--resolution", help="metres per pixel")] = 1.0,
    history: Annotated[int, typer.Option("--history", help="earlier past steps of the dynamic channels")] = 0,
    scale: Annotated[int, typer.Option("--scale", help="PNG pixels per raster pixel")] = 4,
    skip_invalid: SkipOpt = False,
) -> None:
    """Render one request as a picture (--out) and/or the raw raster (--raw).

    Needs the render extra of shifts-bench (a missing one is named with its pip command).
    """
    from benchmark.optional import require

    require("render", purpose="bench data render (OpenCV draws the raster)")
    import numpy as np

    from benchmark.data.preview import picture, write_png
    from benchmark.data.render import RasterConfig
    from benchmark.io import atomic_path

    if out is None and raw is None:
        raise BenchmarkError("nothing to write: give --out x.png and/or --raw x.npy")
    out, raw = check_outputs(Output(out, "--out", (".png",)), Output(raw, "--raw"))  # the raster: any name
    try:
        config = RasterConfig(height_px=size, width_px=size, resolution_m=resolution, history_steps=history)
    except ValueError as error:
        raise BenchmarkError(str(error)) from None
    pic = picture(root, scene, track_id=track, split=split, config=config, skip_invalid=skip_invalid)
    if out is not None:
        write_png(pic.rgb, out, scale=scale)
    if raw is not None:
        with atomic_path(raw) as tmp, open(tmp, "wb") as f:  # a file object: np.save adds no suffix
            np.save(f, pic.raster)
    r = pic.request
    stdout_console().print(f"scene {r.scene_id!r} track {r.track_id} ({pic.split}): raster {tuple(pic.raster.shape)}, "
                  f"speed {r.speed:.2f} m/s, state from past step {r.state.offset}"
                  + "".join(f", wrote {p}" for p in (out, raw) if p is not None), soft_wrap=True)


@data_app.command("ground-truth")
def ground_truth(
    root: DirArg,
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="ground-truth file to write (.pb or .npz)",
                                                show_default=False)] = None,
    split: Annotated[str, typer.Option("--split", help="named split (eval, dev, dev_shifted, ...)")] = "eval",
    skip_invalid: SkipOpt = False,
    workers: WorkersOpt = None,
    old_out: Annotated[Optional[Path], typer.Option("--output", hidden=True)] = None,
) -> None:
    """Write the ground truth of a split (the Shifts Submission format for .pb, or .npz)."""
    from benchmark.data.ground_truth import ground_truth_for
    from benchmark.formats import save_ground_truth

    output = renamed(out, old_out)
    if output is None:
        raise BenchmarkError("nothing to write: give --out FILE (.pb or .npz)")
    output, = check_outputs(Output(output, "--out", (".npz", ".pb")))
    gt = ground_truth_for(root, split, skip_invalid=skip_invalid, workers=workers)
    save_ground_truth(gt, output)
    skipped = gt.metadata.get("skipped", {})
    stdout_console().print(f"wrote {gt.n} requests ({int(gt.is_ood.sum())} shifted) of split {split!r} to {output}"
                  + (f"; skipped: {_skipped(skipped)}" if skipped else ""), soft_wrap=True)
