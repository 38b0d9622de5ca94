"""How large the simulated shift is, next to the real Shifts shift: prints the calibration table.

    python benchmarks/calibrate_shift.py submissions/cnn.npz submissions/constant_velocity.npz
    python benchmarks/calibrate_shift.py --data DIR --split dev runs/cnn-dev.npz

For each submission scored on the split (evaluation by default): minADE and cNLL in distribution and
shifted and their ratio, and the OOD ROC-AUC of its uncertainty (how well U separates shifted from
in-distribution requests). For the dataset itself: the constant-velocity extrapolation's ADE shifted
/ in (one mode, from the requests' current velocity), the share of requests turning or stopping per
split, and the largest share of the training requests that one district holds. The real Shifts
figures printed beside them are the RIP baselines of the Shifts paper (Malinin et al. 2021, Tables 6
and 7); the targets are those the default benchmark is calibrated to.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

# (low, high) ranges of shifted / in-distribution ratios on real Shifts, RIP baselines (paper Tables 6, 7)
SHIFTS_EVAL = {"min_ade": (1.24, 1.31), "cnll": (1.50, 1.65), "ood_roc_auc": (0.49, 0.54)}
SHIFTS_DEV = {"min_ade": (1.09, 1.17), "cnll": (1.42, 1.65), "ood_roc_auc": (None, None)}
# calibration targets of the learned cnn entry (`cpu` preset) and of the dataset
TARGETS = {"min_ade": (1.1, 1.6), "cnll": (1.3, 2.5), "ood_roc_auc": (None, 0.65), "cv_ade": (1.15, None),
           "turn_or_stop": (0.15, None), "district_share": (None, 0.10)}


def _fmt_range(r: tuple[float | None, float | None]) -> str:
    lo, hi = r
    if lo is None and hi is None:
        return "-"
    if lo is None:
        return f"<= {hi:g}"
    if hi is None:
        return f">= {lo:g}"
    return f"{lo:g}-{hi:g}"


def _ok(value: float, r: tuple[float | None, float | None]) -> str:
    lo, hi = r
    inside = (lo is None or value >= lo) and (hi is None or value <= hi)
    return "ok" if inside else "OUT"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("submissions", nargs="*", type=Path, help="submission files scored on the split")
    parser.add_argument("--data", type=Path, default=None, help="dataset folder (default: the embedded default)")
    parser.add_argument("--split", default="eval", choices=("eval", "dev"))
    args = parser.parse_args()

    from benchmark.data.ground_truth import ground_truth_for
    from benchmark.evaluate import evaluate
    from benchmark.formats import load_submission
    from benchmark.world import ensure_benchmark
    from benchmark.world.stats import dataset_stats

    data = args.data or ensure_benchmark("default")
    folder = {"eval": "evaluation", "dev": "development"}[args.split]
    real = SHIFTS_EVAL if args.split == "eval" else SHIFTS_DEV
    print(f"dataset {data}, split {args.split}")
    print(f"{'':28s} {'in':>9s} {'shifted':>9s} {'ratio':>7s} {'real Shifts':>12s} {'target':>10s}")

    if args.submissions:
        gt = ground_truth_for(data, args.split)
        for path in args.submissions:
            sub = load_submission(path, ground_truth=gt)
            result = evaluate(sub, gt, n_resamples=0)
            ins, shifted = result.subsets["in_distribution"], result.subsets["shifted"]
            method = sub.metadata.get("method", "?") if isinstance(sub.metadata, dict) else "?"
            # the targets are set for the cnn entry; other entries are shown for comparison
            calibrated = method == "cnn"
            print(f"{path.name} ({method}; n = {ins.n} in, {shifted.n} shifted)")

            def row(label: str, a: str, b: str, value: float, key: str, digits: int = 2) -> None:
                target = f"{_fmt_range(TARGETS[key]):>10s} {_ok(value, TARGETS[key])}" if calibrated else f"{'':>10s}"
                print(f"  {label:26s} {a:>9s} {b:>9s} {value:7.{digits}f} {_fmt_range(real[key]):>12s} {target}")

            for name in ("min_ade", "cnll"):
                a, b = ins.metrics[name].mean, shifted.metrics[name].mean
                row(name, f"{a:.3f}", f"{b:.3f}", b / a, name)
            row("OOD ROC-AUC of U", "", "", result.subsets["full"].ood_roc_auc, "ood_roc_auc", digits=3)

    stats = dataset_stats(data)
    rows = stats[stats.track == "*"].set_index(["split", "subset"])
    a, b = rows.loc[(folder, "in"), "cv_ade"], rows.loc[(folder, "shifted"), "cv_ade"]
    print("dataset")
    print(f"  {'constant-velocity ADE':26s} {a:9.3f} {b:9.3f} {b / a:7.2f} {'':>12s} "
          f"{_fmt_range(TARGETS['cv_ade']):>10s} {_ok(b / a, TARGETS['cv_ade'])}")
    for (split, subset), row in rows.iterrows():
        share = float(row["turn_or_stop"])
        print(f"  {'turning or stopping':20s} {split + ' ' + subset:>26s} {share:7.1%} {'':>12s} "
              f"{_fmt_range(TARGETS['turn_or_stop']):>10s} {_ok(share, TARGETS['turn_or_stop'])}")
    manifest = data / "manifest.json"
    if manifest.exists():
        runs = json.loads(manifest.read_text(encoding="utf-8")).get("runs", [])
        per_district = Counter()
        for r in runs:
            if r["key"].startswith("train-") and "district" in r:
                per_district[r["district"]] += r["requests"]
        if per_district:
            name, top = per_district.most_common(1)[0]
            share = top / sum(per_district.values())
            print(f"  {'largest train district':26s} {name:>19s} {share:7.1%} {'':>12s} "
                  f"{_fmt_range(TARGETS['district_share']):>10s} {_ok(share, TARGETS['district_share'])}"
                  f"  ({len(per_district)} districts)")


if __name__ == "__main__":
    from benchmark.errors import BenchmarkError

    try:
        main()
    except BenchmarkError as e:  # a bad file or folder: one line, no traceback
        raise SystemExit(f"error: {e}") from None
