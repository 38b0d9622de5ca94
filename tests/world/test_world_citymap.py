"""Map conversion: polygons, light states, give-way flags and sections on a small built network."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmark.formats import shifts_pb2 as pb
from benchmark.world.cities import city
from benchmark.world.citymap import CityMap, buffer_polyline, light_state, path_graph, read_city_map, road_polygons
from benchmark.world.districts import District
from benchmark.world.network import build_network


def test_buffer_polyline_is_a_flat_capped_rectangle():
    poly = buffer_polyline(np.array([[0.0, 0.0], [10.0, 0.0]]), 2.0)
    np.testing.assert_allclose(poly, [[0, 2], [10, 2], [10, -2], [0, -2]])


@pytest.mark.parametrize("char, state", [("G", pb.STATE_GREEN), ("g", pb.STATE_GREEN), ("y", pb.STATE_YELLOW),
                                         ("r", pb.STATE_RED), ("u", pb.STATE_RED_YELLOW), ("o", pb.STATE_NOT_WORKING),
                                         ("O", pb.STATE_DISABLED), ("?", pb.STATE_UNKNOWN)])
def test_light_state(char, state):
    assert light_state(char) == state


def _square_city(raster: np.ndarray) -> CityMap:
    empty = np.zeros((0, 4))
    return CityMap([], np.zeros(0), np.zeros(0, bool), np.zeros(0, int), empty, [], np.zeros(0, int), empty, [],
                   raster, (0.0, 0.0))


def test_road_polygons_have_exterior_and_hole_rings():
    # a 40 m square ring road, 0.5 m pixels: one exterior and one hole, both in world coordinates
    img = np.zeros((100, 100), dtype=np.uint8)
    img[10:90, 10:90] = 255
    img[30:70, 30:70] = 0
    rings = road_polygons(_square_city(img), np.array([25.0, 25.0]), 30.0)
    assert len(rings) == 2
    spans = sorted(float(r[:, 0].max() - r[:, 0].min()) for r in rings)
    assert spans[0] == pytest.approx(20.0, abs=1.0) and spans[1] == pytest.approx(40.0, abs=1.0)


def test_road_polygons_are_clipped_to_the_crop():
    img = np.full((400, 400), 255, dtype=np.uint8)  # road everywhere on a 200 m square
    (ring,) = road_polygons(_square_city(img), np.array([100.0, 100.0]), 20.0)
    assert ring[:, 0].min() >= 79.0 and ring[:, 0].max() <= 121.0


ORIGIN = (12000.0, 8000.0)


def signalised_grid(rotation_deg: float = 0.0) -> District:
    """A 6 x 6 grid of 150 m blocks, every junction signalised, two lanes and left-turn pockets."""
    return District(
        track="Moscow", index=0, family="grid",
        layout_args=("--grid", "--grid.number", "6", "--grid.length", "150", "--grid.attach-length", "80"),
        roundabouts=None, control="traffic_light", control_purity=1.0, lanes=2, random_lanes=False,
        lane_width_m=3.5, speed_limit_ms=13.89, turn_pocket_m=30.0, tls_cycle_s=80, rotation_deg=rotation_deg,
        curve=0.0, vehicles_per_km_h=150.0, origin_m=ORIGIN,
    )


@pytest.fixture(scope="module")
def moscow(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, CityMap]:
    pytest.importorskip("sumo")
    folder = tmp_path_factory.mktemp("moscow")
    net = build_network(signalised_grid(), city("Moscow"), 3, folder)
    return net, read_city_map(net, ORIGIN)


def _lane_directions_deg(m: CityMap) -> np.ndarray:
    """Direction of every normal lane's first segment, degrees in [0, 90) (a grid's axes fold onto one value)."""
    d = np.array([c[-1] - c[0] for c in m.lane_centers if len(c) == 2])
    return np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 90.0


def test_a_rotated_district_is_rotated(tmp_path: Path):
    pytest.importorskip("sumo")
    net = build_network(signalised_grid(rotation_deg=30.0), city("Moscow"), 3, tmp_path)
    folded = _lane_directions_deg(read_city_map(net, ORIGIN))
    # straight lanes of an axis-aligned grid fold onto 0 deg; rotated by 30 deg they fold onto 30
    assert np.median(np.abs(folded - 30.0)) < 1.0


def test_traffic_light_offsets_are_randomised(moscow):
    import re

    offsets = [int(o) for o in re.findall(r'<tlLogic [^>]*offset="(\d+)"', moscow[0].read_text())]
    assert len(offsets) == 36 and len(set(offsets)) > 10


def test_signalised_city_map(moscow):
    _, m = moscow
    assert len(m.sections) > 100 and (m.lane_section > 0).any()
    # every section id is used by exactly one internal lane or crosswalk
    used = np.concatenate([m.lane_section[m.lane_section > 0], m.crosswalk_section[m.crosswalk_section > 0]])
    assert len(np.unique(used)) == len(used) == len(m.sections)
    # left turns at lights yield to oncoming traffic (minor green), straight ones do not
    assert 0.05 < m.lane_gives_way.mean() < 0.6
    assert (m.crosswalk_section > 0).all()
    # coordinates carry the city's origin
    assert m.lane_box[:, 0].min() > ORIGIN[0] - 50


def test_path_graph_of_a_crop(moscow):
    _, m = moscow
    center = m.junctions[len(m.junctions) // 2]
    graph, used = path_graph(m, center, 60.0)
    assert len(graph.lanes) > 10 and len(graph.crosswalks) >= 4 and len(graph.road_polygons) >= 1
    lane_sections = {lane.traffic_light_section_ids.main_section_id for lane in graph.lanes} - {0}
    assert lane_sections <= set(used)
    assert all(len(cw.control_rules) == 2 for cw in graph.crosswalks)
