"""Score the committed reference entries on the default benchmark and record their figures.

    python benchmarks/reference_scores.py            # print the table, check against the record
    python benchmarks/reference_scores.py --write    # rewrite docs/reference_scores.json

Scores every ``submissions/*.npz`` against the evaluation split of the embedded default benchmark
(generated on first use), without bootstrap, and prints the table of docs/training.md. With
``--write`` the figures, the labels and the ground truth's fingerprint go to
``docs/reference_scores.json``, which ``tests/test_reference_entries.py`` checks on every CI run.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from benchmark.formats import load_ground_truth
from benchmark.io import atomic_write_text
from benchmark.reference import differences, markdown_table, read_reference, reference_record
from benchmark.world.default import default_ground_truth

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "docs" / "reference_scores.json"
ORDER = ("sbteam.npz", "cnn.npz", "constant_velocity.npz")  # table order: the published ranking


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
