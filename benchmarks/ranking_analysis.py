"""Why the reference entries rank as they do: the expected ranking checked, per city, weather and
trajectory tag, and the learning curves of the training runs.

    python benchmarks/ranking_analysis.py                        # submissions/*.npz on the default eval split
    python benchmarks/ranking_analysis.py a.npz b.npz --runs runs/ --split dev

Checks, on the full set of the split: the entries order the same way on R-AUC of cNLL, cNLL and
minADE (the published ranking: the transformer, then the CNN, then constant velocity); every learned
entry is worse shifted than in distribution (cNLL and minADE); its uncertainty is informative (R-AUC
of cNLL closer to the optimal retention than to the random one, i.e. ``(random - R-AUC) / (random -
optimal) > 0.5``). Then the per-tag table (n, cNLL, minADE of every entry for each value of the city,
precipitation and trajectory tags) and, for every run folder under ``--runs``, the dev figures by epoch
from its ``last.pt`` and the epoch ``best.pt`` holds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from benchmark.evaluate import evaluate
from benchmark.formats import load_ground_truth, load_submission
from benchmark.world.default import default_ground_truth

ROOT = Path(__file__).resolve().parents[1]
EXPECTED_ORDER = ("sbteam", "cnn", "constant_velocity")  # best first
RANKED = (("r_auc", "cnll", "R-AUC cNLL"), ("mean", "cnll", "cNLL"), ("mean", "min_ade", "minADE"))
TAGS = ("track", "precipitation", "kMoveLeft", "kMoveRight", "kMoveForward", "kAcceleration", "kDeceleration",
        "kUniform", "kStopping", "kStarting", "kStationary")


def _value(result, subset: str, what: str, metric: str) -> float:
    summary = result.subsets[subset].metrics[metric]
    return float(getattr(summary, what))


def ranking_checks(results: dict) -> list[tuple[bool, str]]:
    """(holds, statement) for each expectation."""
    checks = []
    named = [n for n in EXPECTED_ORDER if n in results]
    for what, metric, label in RANKED:
        values = {n: _value(results[n], "full", what, metric) for n in named}
        order = sorted(values, key=values.get)
        text = " < ".join(f"{n} {values[n]:.3f}" for n in order)
        checks.append((order == named, f"{label} full: {text} (expected {' < '.join(named)})"))
    for name in (n for n in results if n != "constant_velocity"):
        r = results[name]
        for metric in ("cnll", "min_ade"):
            i, s = _value(r, "in_distribution", "mean", metric), _value(r, "shifted", "mean", metric)
            checks.append((s > i, f"{name}: {metric} shifted {s:.3f} vs in distribution {i:.3f} (ratio {s / i:.2f})"))
        m = r.subsets["full"].metrics["cnll"]
        share = (m.r_auc_random - m.r_auc) / (m.r_auc_random - m.r_auc_optimal)
        checks.append((share > 0.5, f"{name}: R-AUC cNLL {m.r_auc:.2f} between optimal {m.r_auc_optimal:.2f} and "
                                    f"random {m.r_auc_random:.2f}: {share:.0%} of the way to optimal"))
    return checks


def tag_table(results: dict) -> list[str]:
    """Lines: tag, value, n, then cNLL / minADE of each entry."""
    names = list(results)
    lines = [f"{'tag':14s} {'value':18s} {'n':>6s}  " + "  ".join(f"{n[:18]:>18s}" for n in names),
             f"{'':40s}" + "  ".join(f"{'cNLL / minADE':>18s}" for _ in names)]
    first = results[names[0]].breakdown
    for tag in TAGS:
        if tag not in first.index.get_level_values(0):
            continue
        for value in first.loc[tag].index:
            n = int(first.loc[(tag, value), "n"])
            cells = [f"{results[k].breakdown.loc[(tag, value), 'cnll_mean']:8.1f} / "
                     f"{results[k].breakdown.loc[(tag, value), 'min_ade_mean']:6.3f}" for k in names]
            lines.append(f"{tag:14s} {str(value):18s} {n:6d}  " + "  ".join(f"{c:>18s}" for c in cells))
    return lines


def learning_curves(runs: Path) -> list[str]:
    """Dev figures by epoch of every training run under ``runs`` (reads ``member-*/last.pt``)."""
    import torch

    lines = []
    for last in sorted(runs.glob("*/*/member-*/last.pt")):
        state = torch.load(last, map_location="cpu", weights_only=False)
        lines.append(f"{last.relative_to(runs)}: best.pt = epoch {state.get('best_epoch')} "
                     f"(by {state.get('train_config', {}).get('select_by', 'cnll_in')})")
        for record in state.get("history", []):
            dev = record.get("dev", {})
            shown = " ".join(f"{k} {dev[k]:.3f}" for k in ("r_auc_cnll_all", "cnll_in", "cnll_shifted", "min_ade_in",
                                                          "min_ade_shifted") if k in dev)
            lines.append(f"  epoch {record['epoch']}: loss {record['loss']:.2f}, {record['samples_per_s']:.0f}/s; {shown}")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("submissions", nargs="*", type=Path)
    parser.add_argument("--split", default="eval", help="split of the default benchmark (eval or dev)")
    parser.add_argument("--runs", type=Path, default=ROOT / "runs", help="training run folders for the curves")
    args = parser.parse_args(argv)
    files = args.submissions or sorted((ROOT / "submissions").glob("*.npz"))
    gt = load_ground_truth(default_ground_truth("default", args.split))
    results = {p.stem: evaluate(load_submission(p, ground_truth=gt), gt, n_resamples=0) for p in files}
    results = dict(sorted(results.items(), key=lambda kv: EXPECTED_ORDER.index(kv[0])
                          if kv[0] in EXPECTED_ORDER else len(EXPECTED_ORDER)))
    print(f"# expected ranking on the {args.split} split ({len(gt.scene_id)} requests)")
    checks = ranking_checks(results)
    for holds, text in checks:
        print(f"{'holds ' if holds else 'FAILS '} {text}")
    print(f"\n# per tag ({args.split})")
    print("\n".join(tag_table(results)))
    if args.runs.is_dir():
        print(f"\n# learning curves ({args.runs})")
        print("\n".join(learning_curves(args.runs)))
    return 0 if all(h for h, _ in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
