"""Score the committed reference entries on the default benchmark and record their figures.

    python benchmarks/reference_scores.py            # print the table, check against the record
    python benchmarks/reference_scores.py --write    # rewrite docs/reference_scores.json

Scores every ``submissions/*.npz`` against the evaluation split of the embedded default benchmark
(generated on first use), without bootstrap (the point estimates the tables print), and prints the
table of docs/training.md. With ``--write`` the figures, the labels and the fingerprint of the ground
truth go to ``docs/reference_scores.json``. ``tests/test_reference_entries.py`` uses this script's
functions: it simulates the evaluation split again, scores every committed entry against it and fails
when a figure moved, so a change to the simulator, the ground-truth writer or the scorer cannot pass
silently.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from benchmark.evaluate import EvaluationResult, evaluate
from benchmark.formats import GroundTruth, load_ground_truth, load_submission
from benchmark.formats.ground_truth import ground_truth_fingerprint
from benchmark.io import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "docs" / "reference_scores.json"
ORDER = ("sbteam.npz", "cnn.npz", "constant_velocity.npz")  # table order: the published ranking
SCHEMA_VERSION = 1
# (key, subset, metric, what): "r_auc" is the R-AUC of the metric on its retention curve, else its mean
FIGURES = (
    ("r_auc_cnll_full", "full", "cnll", "r_auc"),
    ("cnll_in", "in_distribution", "cnll", "mean"),
    ("cnll_shifted", "shifted", "cnll", "mean"),
    ("cnll_full", "full", "cnll", "mean"),
    ("min_ade_in", "in_distribution", "min_ade", "mean"),
    ("min_ade_shifted", "shifted", "min_ade", "mean"),
    ("min_ade_full", "full", "min_ade", "mean"),
    ("min_fde_full", "full", "min_fde", "mean"),
)
HEADERS = ("R-AUC cNLL full", "cNLL in", "cNLL shifted", "cNLL full", "minADE in", "minADE shifted",
           "minADE full", "minFDE full", "OOD ROC-AUC")
DIGITS = (1, 1, 1, 1, 3, 3, 3, 3, 3)  # as printed in the table


def reference_figures(result: EvaluationResult) -> dict[str, float]:
    """The figures of :data:`FIGURES` and ``ood_roc_auc`` (of the full set) of one evaluation."""
    out: dict[str, float] = {}
    for key, subset, metric, what in FIGURES:
        summary = result.subsets[subset].metrics[metric]
        out[key] = float(summary.r_auc if what == "r_auc" else summary.mean)
    out["ood_roc_auc"] = float(result.subsets["full"].ood_roc_auc)
    return out


def reference_record(gt: GroundTruth, files: Mapping[str, Path], label: Callable[[str, dict], str]) -> dict[str, Any]:
    """The record of ``files`` (name -> submission path) scored against ``gt`` without bootstrap, in
    the layout of ``docs/reference_scores.json``; ``label(name, metadata)`` names each entry."""
    entries = {}
    for name, path in files.items():
        result = evaluate(load_submission(path, ground_truth=gt), gt, n_resamples=0)
        entries[name] = {"label": label(name, dict(result.submission_metadata)), **reference_figures(result)}
    return {"schema_version": SCHEMA_VERSION,
            "ground_truth": {"preset": "default", "seed": 0, "split": "eval", "requests": len(gt.scene_id),
                             "sha256": ground_truth_fingerprint(gt)},
            "entries": entries}


def read_reference(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The recorded figures (``{"schema_version", "ground_truth", "entries": {file: {figure: value}}}``)."""
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    if doc.get("schema_version") != SCHEMA_VERSION:
        raise ValueError(f"{path}: schema_version {doc.get('schema_version')!r}, expected {SCHEMA_VERSION}")
    return doc


def differences(recorded: dict[str, Any], found: dict[str, Any], rel: float = 1e-9) -> list[str]:
    """Every way ``found`` (the same layout as the record) differs from ``recorded``: entries missing
    or extra, a label or fingerprint changed, a figure off by more than ``rel`` relative."""
    problems = []
    if recorded["ground_truth"] != found["ground_truth"]:
        problems.append(f"ground truth {found['ground_truth']} != recorded {recorded['ground_truth']}")
    for name in sorted(set(recorded["entries"]) ^ set(found["entries"])):
        side = "recorded, not found" if name in recorded["entries"] else "found, not recorded"
        problems.append(f"{name}: {side}")
    for name in sorted(set(recorded["entries"]) & set(found["entries"])):
        want, got = recorded["entries"][name], found["entries"][name]
        for key in sorted(set(want) | set(got)):
            a, b = want.get(key), got.get(key)
            if isinstance(a, float) and isinstance(b, float):
                if not abs(a - b) <= rel * max(abs(a), abs(b), 1e-12):
                    problems.append(f"{name}: {key} {b!r} != recorded {a!r}")
            elif a != b:
                problems.append(f"{name}: {key} {b!r} != recorded {a!r}")
    return problems


def markdown_table(entries: dict[str, dict[str, float]], labels: dict[str, str]) -> str:
    """The docs table: one row per entry in the given order, best value of each column in bold."""
    keys = [key for key, *_ in FIGURES] + ["ood_roc_auc"]
    lines = ["| entry | " + " | ".join(HEADERS) + " |", "| --- |" + " --- |" * len(HEADERS)]
    best = {k: min(e[k] for e in entries.values()) for k in keys[:-1]}
    for name, figures in entries.items():
        cells = []
        for k, digits in zip(keys, DIGITS):
            cell = f"{figures[k]:.{digits}f}"
            cells.append(f"**{cell}**" if k in best and round(figures[k], digits) == round(best[k], digits) else cell)
        lines.append(f"| {labels.get(name, name)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def label(file: str, metadata: dict) -> str:
    """``cnn `cpu`, 4 epochs (`cnn.npz`)``: method, preset and epochs from the submission's metadata."""
    train = (metadata.get("config") or {}).get("train")
    epochs = f", {train['adamw_epochs'] + train['sgd_epochs']} epochs" if train else ""
    return f"{metadata.get('method', file)} `{metadata.get('preset', '?')}`{epochs} (`{file}`)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"rewrite {RECORD.relative_to(ROOT)}")
    parser.add_argument("--submissions", type=Path, default=ROOT / "submissions")
    args = parser.parse_args(argv)

    from benchmark.world.default import default_ground_truth

    gt = load_ground_truth(default_ground_truth("default", "eval"))
    files = sorted(args.submissions.glob("*.npz"), key=lambda p: (ORDER.index(p.name) if p.name in ORDER else 99, p.name))
    doc = reference_record(gt, {p.name: p for p in files}, label)
    entries = doc["entries"]
    print(markdown_table(entries, {k: v["label"] for k, v in entries.items()}), end="")
    if args.write:
        atomic_write_text(RECORD, json.dumps(doc, indent=1) + "\n")
        print(f"wrote {RECORD}")
        return 0
    if RECORD.exists():
        problems = differences(read_reference(RECORD), json.loads(json.dumps(doc)))
        for problem in problems:
            print(f"differs from the record: {problem}")
        print("matches the record" if not problems else f"rerun with --write once the change is understood")
        return 1 if problems else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
