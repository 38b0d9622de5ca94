"""Write the reference entries' weights into the package (``baselines/weights/<name>-<preset>.pt``).

Run after ``bench reproduce --submissions-dir submissions`` has trained the learned reference entries
on the default benchmark: for each learned baseline at its default preset and seed 0, the finished
run folder in ``--runs-dir`` is read (never trained here: a missing or unfinished run is an error) and
its members' ``best.pt`` states are written with the run's config, seed, training time, best epochs
and the training split's content digest (:mod:`baselines.reference_weights`)::

    python benchmarks/ship_reference_weights.py [--runs-dir runs] [--baseline cnn --baseline vit_transformer]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from baselines.checkpoint import load_checkpoint
from baselines.reference_weights import content_digest, save_reference
from baselines.registry import get_baseline
from baselines.run import default_data_dir, open_split, resolve_config, run_folder, train_baseline
from benchmark.errors import BenchmarkError


def ship(name: str, runs_dir: Path, out: Path | None, data_dir: Path | None = None, preset: str | None = None) -> Path:
    """Write the reference weights of ``name`` (default preset, seed 0) from its finished run in ``runs_dir``."""
    spec = get_baseline(name)
    preset = preset or spec.default_preset
    config = resolve_config(spec, preset, None)
    data_dir = data_dir or default_data_dir()
    train_split = open_split(data_dir, "train", raster=False)
    run_dir, _ = run_folder(name, preset, config, 0, train_split, runs_dir)
    last = [run_dir / f"member-{m}" / "last.pt" for m in range(config.ensemble.size)]
    if not all(p.is_file() and load_checkpoint(p, "cpu").get("completed") for p in last):
        raise BenchmarkError(f"{run_dir}: no finished run of {name} {preset} seed 0 on the default benchmark; run "
                             "bench reproduce --submissions-dir submissions first")
    trained = train_baseline(name, preset, data_dir=data_dir, runs_dir=runs_dir, reference=False)  # reuses the run
    if not trained.reused:
        raise BenchmarkError(f"{run_dir}: the run was not finished and has been trained further; run this again")
    return save_reference(trained, content_digest(train_split.index), out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs-dir", type=Path, default=Path("runs"))
    parser.add_argument("--baseline", action="append", default=[], help="default: cnn and vit_transformer")
    parser.add_argument("--out", type=Path, default=None, help="weights folder (default: baselines/weights)")
    args = parser.parse_args()
    try:
        for name in args.baseline or ["cnn", "vit_transformer"]:
            path = ship(name, args.runs_dir, args.out)
            print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
    except BenchmarkError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
