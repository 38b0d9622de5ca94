"""Score your own model: predict every request of a split, write the submission .npz, score it.

    python examples/score_my_model.py                      # the embedded benchmark (simulated on first use)
    python examples/score_my_model.py --data SHIFTS_DIR    # a Shifts download (SHIFTS_DIR/evaluation_pb, ...)
"""

import argparse
import json

import numpy as np

from benchmark.data import SceneReader, index_ground_truth, open_split
from benchmark.evaluate import evaluate
from benchmark.formats import load_submission


def my_model(item):
    """One request in (metres and m/s in the agent frame: the agent at the origin heading +x); out: K
    trajectories (K, 25, 2) at 0.2 s .. 5 s, K weights summing to 1, and U (higher = less certain)."""
    t = np.arange(1, 26)[:, None] * 0.2  # (25, 1) seconds ahead
    keep_going = item["velocity"] * t  # (25, 2)
    slow_down = item["velocity"] * (t - t**2 / 10)
    uncertainty = float(np.linalg.norm(item["velocity"]))  # faster: less certain
    return np.stack([keep_going, slow_down]), np.array([0.7, 0.3]), uncertainty


parser = argparse.ArgumentParser()
parser.add_argument("--data", help="a Shifts dataset folder; default: the embedded benchmark")
parser.add_argument("--preset", default="default", help="the embedded benchmark's preset (tiny, small, default)")
parser.add_argument("--split", default="eval")
parser.add_argument("--out", default="my_model.npz")
args = parser.parse_args()
if args.data is None:
    from benchmark.world import ensure_benchmark

    args.data = ensure_benchmark(args.preset)
index = open_split(args.data, args.split)
reader = SceneReader(index, raster_config=None)  # RasterConfig() adds item["raster"] (17, 128, 128)
trajectories, weights, uncertainty = zip(*(my_model(reader.item(i)) for i in range(index.n)))
np.savez(args.out, scene_id=index.request_scene_id, track_id=index.track_id,
         trajectories=np.array(trajectories, np.float32), weights=np.array(weights, np.float32),
         uncertainty=np.array(uncertainty, np.float32), metadata=json.dumps({"team": "me", "method": "my model"}))
ground_truth = index_ground_truth(index)
result = evaluate(load_submission(args.out, ground_truth=ground_truth), ground_truth)
for name, subset in result.subsets.items():
    if not subset.n:
        continue
    m = subset.metrics
    print(f"{name}: {subset.n} requests, R-AUC cNLL {m['cnll'].r_auc:.2f} [{m['cnll'].r_auc_ci95.low:.2f}, "
          f"{m['cnll'].r_auc_ci95.high:.2f}], cNLL {m['cnll'].mean:.2f}, minADE {m['min_ade'].mean:.3f} m")
print(f"wrote {args.out}")
