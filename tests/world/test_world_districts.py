"""Districts: the in-distribution city is large and varied, the shifted cities are other mixtures."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from benchmark.world.cities import CITIES
from benchmark.world.presets import preset
from benchmark.world.runs import district_of


def _districts(track: str, n: int):
    return [district_of(track, i, 0) for i in range(n)]


def test_moscow_districts_span_families_controls_lanes_and_orientations():
    ds = _districts("Moscow", preset("default").moscow_districts)
    families = Counter(d.family for d in ds)
    assert len(families) >= 5 and max(families.values()) <= 0.4 * len(ds)
    assert {d.control for d in ds} >= {"traffic_light", "priority", "allway_stop"}
    assert min(d.lanes for d in ds) == 1 and max(d.lanes for d in ds) >= 3
    widths = [d.lane_width_m for d in ds]
    assert 3.0 <= min(widths) and max(widths) <= 3.75 and max(widths) - min(widths) > 0.4
    speeds = [d.speed_limit_ms * 3.6 for d in ds]
    assert 30 - 0.1 <= min(speeds) and max(speeds) <= 80 + 0.1 and max(speeds) - min(speeds) >= 30
    folded = np.array([d.rotation_deg for d in ds]) % 90.0
    assert np.histogram(folded, bins=6, range=(0, 90))[0].min() >= 1  # no orientation of a grid dominates
    assert len({d.origin_m for d in ds}) == len(ds)


def test_districts_are_drawn_deterministically_and_differ_by_seed():
    assert district_of("TelAviv", 3, 0) == district_of("TelAviv", 3, 0)
    assert district_of("TelAviv", 3, 0) != district_of("TelAviv", 3, 1)


def test_shifted_cities_reach_past_moscow():
    moscow = CITIES["Moscow"]
    tel_aviv, ann_arbor, modiin = CITIES["TelAviv"], CITIES["AnnArbor"], CITIES["Modiin"]
    assert tel_aviv.lane_width_m[0] < moscow.lane_width_m[0]  # narrower lanes
    assert ann_arbor.lane_width_m[1] > moscow.lane_width_m[1]  # wider lanes
    assert tel_aviv.geometry.organic_min_angle_deg[1] <= moscow.geometry.organic_min_angle_deg[0]  # sharper angles
    assert "right_before_left" in dict(tel_aviv.controls) and "right_before_left" not in dict(moscow.controls)
    assert dict(modiin.families)["roundabouts"] > 3 * dict(moscow.families)["roundabouts"]
    assert modiin.geometry.roundabout_radius_m[0] < moscow.geometry.roundabout_radius_m[0]


def test_default_plan_spreads_train_over_districts_and_reuses_them_for_in_distribution():
    plan = preset("default").plan()
    train = Counter(d for split, track, _, d, _, _ in plan if split == "train")
    assert len(train) >= 30 and max(train.values()) == min(train.values())  # equal recorded time each
    for split in ("development", "evaluation"):
        moscow = {d for s, track, _, d, _, _ in plan if s == split and track == "Moscow"}
        assert moscow and moscow <= set(train)


@pytest.mark.slow
def test_small_preset_trains_on_many_districts_whose_lanes_point_everywhere(tmp_path: Path):
    pytest.importorskip("sumo", reason="the simulated benchmark needs eclipse-sumo")
    from benchmark.formats import shifts_pb2 as pb
    from benchmark.world.generate import generate

    root = generate("small", tmp_path / "small", seed=0, workers=2)
    manifest = json.loads((root / "manifest.json").read_text())
    train = Counter()
    for run in manifest["runs"]:
        if run["key"].startswith("train-"):
            train[run["district"]] += run["requests"]
    assert len(train) == preset("small").moscow_districts
    assert max(train.values()) <= 0.4 * sum(train.values())
    directions, lengths = [], []
    for f in sorted((root / "train_pb").glob("*/*.pb")):
        for lane in pb.Scene.FromString(f.read_bytes()).path_graph.lanes:
            d = np.diff(np.array([[c.x, c.y] for c in lane.centers]), axis=0)
            directions.append(np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 90.0)
            lengths.append(np.hypot(d[:, 0], d[:, 1]))
    hist = np.histogram(np.concatenate(directions), bins=18, range=(0, 90), weights=np.concatenate(lengths))[0]
    hist = hist / hist.sum()
    # one axis-aligned grid puts nearly all lane length into the 5-degree bin at 0 (its axes fold together)
    assert len(directions) > 500 and hist.max() < 0.5 and hist[0] < 0.2
