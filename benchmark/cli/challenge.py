"""``bench challenge prepare`` and ``bench challenge audit``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from benchmark.cli.common import Output, app, check_outputs
from benchmark.cli.render import print_whole, stdout_console

challenge_app = typer.Typer(help="Run a challenge: publish scenes without futures or anything naming their shift, "
                            "keep the ground truth, audit the public copy.", no_args_is_help=True,
                            rich_markup_mode=None)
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

    out, ground_truth = check_outputs(Output(out, "--out", folder=True),
                                      Output(ground_truth, "--ground-truth", (".npz",)))
    summary = prepare_challenge(dataset, out, ground_truth, split=split, seed=seed, keep_tags=keep_tag or (),
                                shard_size=shard_size)
    unturned = f", {summary.n_unturned} moved but not turned" if summary.n_unturned else ""
    stdout_console().print(f"wrote {summary.n_scenes} scenes ({summary.n_requests} requests{unturned}) to "
                           f"{summary.public_dir}; ground truth {summary.ground_truth_path} (it holds the key: keep "
                           "it private)", markup=False, soft_wrap=True)


@challenge_app.command("audit")
def challenge_audit_command(
    root: Annotated[Path, typer.Argument(help="The copy to audit: a public folder, or a full dataset to compare.")],
    ground_truth: Annotated[Path, typer.Option("--ground-truth", "-g", help="Ground truth of the copy's requests.")],
    reference: Annotated[Path, typer.Option(help="A dataset folder with the training data (<reference>/train_pb).")],
    folder: Annotated[str | None, typer.Option(help="The scene folder to audit; default: the copy's only one, or "
                                               "the ground truth's split's.", show_default=False)] = None,
    permutations: Annotated[int, typer.Option(help="Label permutations of each chance band.")] = 2000,
    seed: Annotated[int, typer.Option(help="Seed of the permutations.")] = 0,
    json_out: Annotated[Path | None, typer.Option("--json", help="Also write the audit as JSON here.",
                                                  show_default=False)] = None,
) -> None:
    """Try the cheap shortcuts (tags, coordinates, ids, file order, scene size, ...) on a copy and print the
    OOD ROC-AUC each reaches, with its 95% chance band."""
    from benchmark.challenge.audit import audit_leaks
    from benchmark.formats import load_ground_truth
    from benchmark.io import atomic_write_text

    json_out, = check_outputs(Output(json_out, "--json", (".json",)))
    audit = audit_leaks(root, load_ground_truth(ground_truth), reference, folder=folder,
                        n_permutations=permutations, seed=seed)
    table = Table(title=f"{root} ({audit.folder}): {audit.n_scenes} scenes ({audit.n_shifted_scenes} shifted), "
                  f"{audit.n_requests} requests")
    for col in ("shortcut", "kind", "OOD ROC-AUC", "chance 95%", "U"):
        table.add_column(col, justify="right" if col in ("OOD ROC-AUC", "chance 95%") else "left")
    for s in audit.shortcuts:
        flag = "" if s.within_chance else " *"
        table.add_row(s.name, s.kind, f"{s.auc:.3f}{flag}", f"{s.chance_low:.2f}-{s.chance_high:.2f}", s.description)
    console = stdout_console()
    print_whole(console, [table])
    leaks = audit.leaks()
    console.print("metadata shortcuts outside their chance band (*): "
                  + (", ".join(s.name for s in leaks) if leaks else "none"), markup=False, soft_wrap=True)
    if json_out is not None:
        atomic_write_text(json_out, json.dumps(audit.to_json_dict(), indent=1) + "\n")
        console.print(f"wrote {json_out}", markup=False, soft_wrap=True)
