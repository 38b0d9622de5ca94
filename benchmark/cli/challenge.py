"""``bench challenge prepare``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from benchmark.cli import app
from benchmark.cli.render import stdout_console

challenge_app = typer.Typer(help="Run a challenge: publish scenes without futures or anything naming their shift, "
                            "keep the ground truth.", no_args_is_help=True)
app.add_typer(challenge_app, name="challenge")


@challenge_app.command("prepare")
def challenge_prepare_command(
    dataset: Annotated[Path, typer.Argument(help="A Shifts dataset folder (<root>/<folder>_pb/...).")],
    out: Annotated[Path, typer.Option(help="Public folder: the scenes without their futures.")],
    ground_truth: Annotated[Path, typer.Option("--ground-truth", "-g",
                                               help="Where to write the private ground truth (.npz, with the key).")],
    split: Annotated[str, typer.Option(help="The split to publish: eval, dev (a validation copy), or a folder name.")
                     ] = "eval",
    seed: Annotated[int | None, typer.Option(help="Derive the key from this seed (a reproducible copy; keep it "
                                             "private); default: a random key.", show_default=False)] = None,
    keep_tag: Annotated[list[str] | None, typer.Option(
        "--keep-tag", help="A scene tag the public copy keeps (day_time, season, sun_phase); repeatable. "
        "Default: none.", show_default=False)] = None,
    shard_size: Annotated[int, typer.Option(help="Scene files per public shard folder.")] = 1000,
) -> None:
    """Publish a split's scenes without futures, tags or anything else naming their shift (each scene moved,
    renumbered and renamed under a secret key) and write its ground truth, kept private."""
    from benchmark.challenge import prepare_challenge

    summary = prepare_challenge(dataset, out, ground_truth, split=split, seed=seed, keep_tags=keep_tag or (),
                                shard_size=shard_size)
    unturned = f", {summary.n_unturned} moved but not turned" if summary.n_unturned else ""
    stdout_console().print(f"wrote {summary.n_scenes} scenes ({summary.n_requests} requests{unturned}) to "
                           f"{summary.public_dir}; ground truth {summary.ground_truth_path} (it holds the key: keep "
                           "it private)", markup=False, soft_wrap=True)
