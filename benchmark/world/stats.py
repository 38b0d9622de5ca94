"""Statistics of a dataset folder: what tells whether the simulated shift is real.

Per split and track (and per in-distribution / shifted subset): requests, the speed and acceleration
of the requested vehicles at the prediction time (mean, p50, p95), the share of requests tagged
turning (left or right), stopping and stationary, vehicles per scene at the prediction time, and the
error of a constant-velocity extrapolation of each request's current velocity in its agent frame
(ADE and FDE over 5 s; with one mode minADE equals ADE).

Requests come from the data layer (:mod:`benchmark.data.requests`): the valid requests of each scene
in their agent frame, exactly as the evaluation sees them.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import json

import numpy as np
import pandas as pd

from benchmark.data.arrays import TRAJECTORY_TAGS, scene_to_arrays
from benchmark.data.requests import extract_request, valid_request_mask
from benchmark.data.scene_io import read_scene
from benchmark.errors import BenchmarkError
from benchmark.formats import shifts_pb2 as pb

SPLITS = ("train", "development", "evaluation")
IN_DISTRIBUTION = {"Moscow"}
STEP_S = 0.2


def _scene_files(root: Path, split: str) -> list[Path]:
    return sorted((root / f"{split}_pb").glob("*/*.pb"))


def scene_requests(scene: pb.Scene) -> dict[str, np.ndarray]:
    """Per valid request of ``scene`` (the data layer's agent frame): motion and tags.

    Returns:
        ``velocity`` (N, 2) m/s and ``future`` (N, 25, 2) m in the agent frame, ``speed`` (N,) m/s,
        ``accel`` (N,) |acceleration| m/s^2 at the prediction time, ``tags`` (N, 10) bool.
    """
    arrays = scene_to_arrays(scene)
    ids = arrays.request_track_ids[valid_request_mask(arrays)]
    reqs = [extract_request(arrays, int(t)) for t in ids]
    n_steps = len(scene.future_vehicle_tracks)
    return {
        "velocity": np.array([r.velocity for r in reqs]).reshape(-1, 2),
        "future": np.array([r.ground_truth for r in reqs]).reshape(-1, n_steps, 2),
        "speed": np.array([r.speed for r in reqs], dtype=np.float64),
        "accel": np.array([np.hypot(*r.acceleration) for r in reqs], dtype=np.float64),
        "tags": np.array([[name in r.trajectory_tags for name in TRAJECTORY_TAGS] for r in reqs],
                         dtype=bool).reshape(-1, len(TRAJECTORY_TAGS)),
    }


def _iter_split(root: Path, split: str) -> Iterator[tuple[str, dict[str, np.ndarray], int]]:
    for f in _scene_files(root, split):
        scene = read_scene(f)
        track = pb.Track.Name(scene.scene_tags.track) if scene.scene_tags.track else "unknown"
        agents = len(scene.past_vehicle_tracks[-1].tracks) if len(scene.past_vehicle_tracks) else 0
        yield track, scene_requests(scene), agents


def constant_velocity_errors(velocity: np.ndarray, future: np.ndarray, step_s: float = STEP_S) -> tuple[np.ndarray, np.ndarray]:
    """ADE and FDE of constant-velocity extrapolation.

    Args:
        velocity: (N, 2) current velocity in the agent frame, m/s.
        future: (N, T, 2) ground-truth positions in the agent frame, m.

    Returns:
        (N,) ADE and (N,) FDE in metres; prediction at step t (1-based) is ``velocity * t * step_s``.
    """
    t = np.arange(1, future.shape[1] + 1) * step_s
    pred = velocity[:, None, :] * t[None, :, None]
    err = np.linalg.norm(pred - future, axis=2)
    return err.mean(axis=1), err[:, -1]


def _summary(split: str, subset: str, track: str, parts: list[dict[str, np.ndarray]], agents: list[int]) -> dict:
    cat = {k: np.concatenate([p[k] for p in parts]) for k in ("velocity", "future", "speed", "accel", "tags")} if parts else None
    row: dict[str, object] = {"split": split, "subset": subset, "track": track, "scenes": len(agents)}
    if cat is None or len(cat["speed"]) == 0:
        row["requests"] = 0
        return row
    ade, fde = constant_velocity_errors(cat["velocity"], cat["future"])
    tags = cat["tags"]
    row.update({
        "requests": int(len(ade)),
        "speed_mean": float(cat["speed"].mean()), "speed_p50": float(np.percentile(cat["speed"], 50)),
        "speed_p95": float(np.percentile(cat["speed"], 95)),
        "accel_mean": float(cat["accel"].mean()), "accel_p50": float(np.percentile(cat["accel"], 50)),
        "accel_p95": float(np.percentile(cat["accel"], 95)),
        "turning": float((tags[:, pb.kMoveLeft] | tags[:, pb.kMoveRight]).mean()),
        "stopping": float(tags[:, pb.kStopping].mean()),
        "turn_or_stop": float((tags[:, pb.kMoveLeft] | tags[:, pb.kMoveRight] | tags[:, pb.kStopping]).mean()),
        "stationary": float(tags[:, pb.kStationary].mean()),
        "agents_per_scene": float(np.mean(agents)),
        "cv_ade": float(ade.mean()), "cv_fde": float(fde.mean()),
    })
    return row


def dataset_stats(root: str | Path) -> pd.DataFrame:
    """Statistics of every split of a dataset folder.

    Args:
        root: folder with ``<split>_pb`` sub-folders (generated or a Shifts download).

    Returns:
        One row per (split, track) and per (split, subset) with ``track == "*"``; columns ``split``,
        ``subset`` (``in``/``shifted``), ``track``, ``scenes``, ``requests``, ``speed_mean|p50|p95`` (m/s),
        ``accel_mean|p50|p95`` (m/s^2), ``turning``, ``stopping``, ``turn_or_stop``, ``stationary``
        (shares of requests), ``agents_per_scene``, ``cv_ade``, ``cv_fde`` (m).

    Raises:
        BenchmarkError: when no split folder exists under ``root``.
    """
    root = Path(root)
    if not any((root / f"{s}_pb").is_dir() for s in SPLITS):
        raise BenchmarkError(f"no split folders ({', '.join(s + '_pb' for s in SPLITS)}) in {root}")
    rows = []
    for split in SPLITS:
        by_track: dict[str, tuple[list, list]] = {}
        for track, req, agents in _iter_split(root, split):
            parts, counts = by_track.setdefault(track, ([], []))
            parts.append(req)
            counts.append(agents)
        for subset in ("in", "shifted"):
            names = sorted(t for t in by_track if (t in IN_DISTRIBUTION) == (subset == "in"))
            for t in names:
                rows.append(_summary(split, subset, t, *by_track[t]))
            if names:
                rows.append(_summary(split, subset, "*", [p for t in names for p in by_track[t][0]],
                                     [a for t in names for a in by_track[t][1]]))
    return pd.DataFrame(rows)


def district_stats(root: str | Path) -> pd.DataFrame:
    """What each city of a generated folder is made of: its districts, weighted by requests.

    Reads ``manifest.json`` (the drawn districts and each run's request count), so it describes the
    simulated benchmark only, not a Shifts download.

    Returns:
        One row per (split, track) with ``districts``, ``requests``, the request share of each layout
        family (``grid`` ... ``sparse``) and of each dominant junction control (``traffic_light`` ...
        ``right_before_left``), and request-weighted means of ``lanes``, ``lane_width_m`` and
        ``speed_limit_kmh`` with their minimum and maximum over the districts.

    Raises:
        BenchmarkError: when the folder has no manifest with districts.
    """
    from benchmark.world.cities import CONTROLS, FAMILIES

    path = Path(root) / "manifest.json"
    manifest = json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
    districts = manifest.get("districts")
    if not districts:
        raise BenchmarkError(f"{path} lists no districts (a folder generated by `bench data generate` has them)")
    rows = []
    runs = pd.DataFrame([{"split": r["key"].split("-")[0], "district": r["district"], "requests": r["requests"]}
                         for r in manifest["runs"]])
    runs = runs.join(pd.DataFrame.from_dict(districts, orient="index"), on="district")
    runs["speed_limit_kmh"] = runs["speed_limit_ms"] * 3.6
    for (split, track), g in runs.groupby(["split", "track"], sort=False):
        w = g["requests"].to_numpy(dtype=float)
        total = max(w.sum(), 1.0)
        row: dict[str, object] = {"split": split, "track": track, "districts": g["district"].nunique(),
                                  "requests": int(w.sum())}
        for name in FAMILIES:
            row[name] = float(w[(g["family"] == name).to_numpy()].sum() / total)
        for name in CONTROLS:
            row[name] = float(w[(g["control"] == name).to_numpy()].sum() / total)
        for col in ("lanes", "lane_width_m", "speed_limit_kmh"):
            v = g[col].to_numpy(dtype=float)
            row[col] = float((v * w).sum() / total)
            row[f"{col}_min"], row[f"{col}_max"] = float(v.min()), float(v.max())
        rows.append(row)
    return pd.DataFrame(rows)
