"""The map of a city in Shifts terms, read once from its ``.net.xml`` and cropped per scene.

Lanes are the car lanes of normal and junction-internal edges (centre polylines, speed limit). A lane
gives way when its connection must yield: at unsignalised junctions when the connection state is
minor, equal (right before left), stop or all-way stop; at signalised ones when the link is ever a
minor green ``g``. The flag carries over to the second half of internal lanes split at an internal
junction. Every controlled link (tls id, link index) is a traffic-light section with a global id from
1 (0 means none), placed on the first internal lane of its connection. Crosswalks are the crossing
lanes buffered to their width; a signalised one carries the pedestrian light's rules.

Road surface is rasterised once per city (lanes drawn at their width plus junction shapes, 0.5 m per
pixel); a scene's road polygons are the contours of its crop, exterior rings and holes emitted as
separate rings because the official renderer fills all road polygons in one even-odd pass.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from benchmark.formats import shifts_pb2 as pb

RASTER_RES_M = 0.5
_MINOR_STATES = frozenset("m=swZ")  # minor, equal, stop, all-way stop, zipper: must yield


def light_state(char: str) -> int:
    """Shifts ``TrafficLightState`` value of one SUMO signal character.

    ``G``/``g``/``s`` green (major, minor, right-on-red), ``y`` yellow, ``r`` red, ``u`` red-yellow,
    ``o`` off and blinking (not working), ``O`` off (disabled); anything else unknown.
    """
    return {
        "G": pb.STATE_GREEN, "g": pb.STATE_GREEN, "s": pb.STATE_GREEN, "y": pb.STATE_YELLOW,
        "Y": pb.STATE_YELLOW, "r": pb.STATE_RED, "u": pb.STATE_RED_YELLOW, "o": pb.STATE_NOT_WORKING,
        "O": pb.STATE_DISABLED,
    }.get(char, pb.STATE_UNKNOWN)


def _points(shape: str) -> np.ndarray:
    return np.array([[float(v) for v in p.split(",")[:2]] for p in shape.split()], dtype=np.float64)


def _allows_cars(lane: ET.Element) -> bool:
    allow, disallow = lane.get("allow"), lane.get("disallow")
    if allow is not None:
        return "passenger" in allow.split() or "all" in allow.split()
    return disallow is None or "passenger" not in disallow.split()


def buffer_polyline(points: np.ndarray, half_width: float) -> np.ndarray:
    """Outline of a polyline widened by ``half_width`` on each side with flat caps.

    Args:
        points: (P, 2) polyline, P >= 2.
        half_width: metres to each side.

    Returns:
        (2P, 2) polygon: the left offsets forward, then the right offsets backward.
    """
    d = np.diff(points, axis=0)
    seg = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    # vertex directions: average of neighbouring segments (ends use their only segment)
    tang = np.concatenate([seg[:1], seg[:-1] + seg[1:], seg[-1:]])
    tang /= np.maximum(np.linalg.norm(tang, axis=1, keepdims=True), 1e-9)
    normal = np.stack([-tang[:, 1], tang[:, 0]], axis=1)
    return np.concatenate([points + half_width * normal, (points - half_width * normal)[::-1]])


@dataclass
class CityMap:
    """Map elements of a whole city in world coordinates (SUMO coordinates + the city's origin).

    Attributes:
        lane_centers: per lane a (P, 2) polyline in driving direction.
        lane_speed: (L,) speed limits, m/s.
        lane_gives_way: (L,) bool.
        lane_section: (L,) traffic-light section id, 0 for none.
        lane_box: (L, 4) bounding boxes (xmin, ymin, xmax, ymax).
        crosswalks: per crosswalk a (Q, 2) polygon.
        crosswalk_section: (C,) section id of its pedestrian light, 0 for unsignalised.
        crosswalk_box: (C, 4).
        sections: ``sections[id - 1]`` is the (tls id, link index) of section ``id``.
        raster: road surface, uint8 0/255, row = y, col = x.
        raster_origin: world (x, y) of pixel (0, 0).
    """

    lane_centers: list[np.ndarray]
    lane_speed: np.ndarray
    lane_gives_way: np.ndarray
    lane_section: np.ndarray
    lane_box: np.ndarray
    crosswalks: list[np.ndarray]
    crosswalk_section: np.ndarray
    crosswalk_box: np.ndarray
    sections: list[tuple[str, int]]
    raster: np.ndarray
    raster_origin: tuple[float, float]
    junctions: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


def read_city_map(net: Path, origin: tuple[float, float]) -> CityMap:
    """Read the Shifts map of a SUMO network.

    Args:
        net: the ``.net.xml`` file.
        origin: world offset added to every SUMO coordinate.
    """
    root = ET.parse(net).getroot()
    off = np.asarray(origin, dtype=np.float64)
    lanes = _read_lanes(root, off)
    junction_shapes, junction_xy = _read_junctions(root, off)
    gives_way, section, section_ids, crossing_section = _lane_controls(root, lanes)
    centers, crossings = lanes.centers, lanes.crossings
    cross_polys = [buffer_polyline(p, w / 2.0) for p, w in crossings.values()]
    cross_sec = np.array([crossing_section.get(k, 0) for k in crossings], dtype=np.int64)
    raster, raster_origin = _rasterise(centers, lanes.widths, junction_shapes)
    return CityMap(
        lane_centers=centers,
        lane_speed=np.asarray(lanes.speeds, dtype=np.float64),
        lane_gives_way=gives_way,
        lane_section=section,
        lane_box=_boxes(centers),
        crosswalks=cross_polys,
        crosswalk_section=cross_sec,
        crosswalk_box=_boxes(cross_polys),
        sections=[k for k, _ in sorted(section_ids.items(), key=lambda kv: kv[1])],
        raster=raster,
        raster_origin=raster_origin,
        junctions=np.asarray(junction_xy, dtype=np.float64).reshape(-1, 2),
    )


@dataclass
class _Lanes:
    """The car lanes of a network (normal and internal), and its pedestrian crossings by edge id."""

    ids: list[str] = field(default_factory=list)
    centers: list[np.ndarray] = field(default_factory=list)
    speeds: list[float] = field(default_factory=list)
    widths: list[float] = field(default_factory=list)
    crossings: dict[str, tuple[np.ndarray, float]] = field(default_factory=dict)  # centre line, width


def _read_lanes(root: ET.Element, off: np.ndarray) -> _Lanes:
    lanes = _Lanes()
    for edge in root.iter("edge"):
        function = edge.get("function", "normal")
        for lane in edge.iter("lane"):
            pts = _points(lane.get("shape", "")) + off
            if function == "crossing":
                lanes.crossings[edge.get("id", "")] = (pts, float(lane.get("width", "3.0")))
            elif function in ("normal", "internal") and _allows_cars(lane) and len(pts) >= 2:
                lanes.ids.append(lane.get("id", ""))
                lanes.centers.append(pts)
                lanes.speeds.append(float(lane.get("speed", "13.89")))
                lanes.widths.append(float(lane.get("width", "3.2")))
    return lanes


def _read_junctions(root: ET.Element, off: np.ndarray) -> tuple[list[np.ndarray], list[tuple[float, float]]]:
    """The outlines of the junctions (for the road raster) and the centres of those that are not dead ends."""
    shapes: list[np.ndarray] = []
    centres: list[tuple[float, float]] = []
    for junction in root.iter("junction"):
        if junction.get("type") == "internal":
            continue
        shape = junction.get("shape")
        if shape and len(shape.split()) >= 3:
            shapes.append(_points(shape) + off)
        if junction.get("type") not in ("dead_end",):
            centres.append((float(junction.get("x", "0")) + off[0], float(junction.get("y", "0")) + off[1]))
    return shapes, centres


def _lane_controls(root: ET.Element, lanes: _Lanes) -> tuple[np.ndarray, np.ndarray, dict, dict[str, int]]:
    """Who gives way and which light controls what, from the network's connections.

    Returns:
        ``(gives_way, section, section_ids, crossing_section)``: per lane whether it yields (a minor
        link, or a minor green ``g`` in any phase of its light) and its section (0: none); the section
        number of each ``(light, link index)``, numbered from 1 in order of first use; and the section
        of each crossing edge.
    """
    programs = {tl.get("id", ""): [p.get("state", "") for p in tl.iter("phase")] for tl in root.iter("tlLogic")}
    index = {lid: i for i, lid in enumerate(lanes.ids)}
    gives_way = np.zeros(len(lanes.ids), dtype=bool)
    section = np.zeros(len(lanes.ids), dtype=np.int64)
    section_ids: dict[tuple[str, int], int] = {}
    crossing_section: dict[str, int] = {}

    def section_of(tl: str, link: int) -> int:
        return section_ids.setdefault((tl, link), len(section_ids) + 1)

    connections = list(root.iter("connection"))
    for c in connections:
        tl, via, src, dst = c.get("tl"), c.get("via"), c.get("from", ""), c.get("to", "")
        if tl is not None and dst in lanes.crossings:
            crossing_section[dst] = section_of(tl, int(c.get("linkIndex", "0")))
        if via is None or via not in index or src.startswith(":"):
            continue
        if tl is not None:
            link = int(c.get("linkIndex", "0"))
            section[index[via]] = section_of(tl, link)
            gives_way[index[via]] = any(len(s) > link and s[link] == "g" for s in programs.get(tl, []))
        else:
            gives_way[index[via]] = c.get("state", "M") in _MINOR_STATES
    # second halves of internal lanes split at an internal junction inherit the flag of the first
    for c in connections:
        src, via = c.get("from", ""), c.get("via")
        first = f"{src}_{c.get('fromLane', '0')}"
        if src.startswith(":") and via in index and first in index:
            gives_way[index[via]] |= gives_way[index[first]]
    return gives_way, section, section_ids, crossing_section


def _boxes(polys: list[np.ndarray]) -> np.ndarray:
    if not polys:
        return np.zeros((0, 4))
    return np.array([[p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()] for p in polys])


def _rasterise(
    centers: list[np.ndarray], widths: list[float], junctions: list[np.ndarray]
) -> tuple[np.ndarray, tuple[float, float]]:
    allpts = np.concatenate(centers + junctions) if centers else np.zeros((1, 2))
    lo = np.floor(allpts.min(axis=0)) - 20.0
    hi = np.ceil(allpts.max(axis=0)) + 20.0
    shape = np.ceil((hi - lo) / RASTER_RES_M).astype(int) + 1
    img = np.zeros((int(shape[1]), int(shape[0])), dtype=np.uint8)
    for pts, w in zip(centers, widths):
        px = np.rint((pts - lo) / RASTER_RES_M).astype(np.int32)
        cv2.polylines(img, [px.reshape(-1, 1, 2)], False, 255, thickness=max(1, int(round(w / RASTER_RES_M))))
    polys = [np.rint((p - lo) / RASTER_RES_M).astype(np.int32).reshape(-1, 1, 2) for p in junctions]
    if polys:
        cv2.fillPoly(img, polys, 255)
    return img, (float(lo[0]), float(lo[1]))


def _in_box(boxes: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    if len(boxes) == 0:
        return np.zeros(0, dtype=bool)
    return (boxes[:, 2] >= lo[0]) & (boxes[:, 0] <= hi[0]) & (boxes[:, 3] >= lo[1]) & (boxes[:, 1] <= hi[1])


def _set_points(poly: pb.Polygon | object, pts: np.ndarray) -> None:
    target = poly.points  # type: ignore[attr-defined]
    for x, y in pts:
        v = target.add()
        v.x, v.y = float(x), float(y)


def road_polygons(city: CityMap, center: np.ndarray, half_size_m: float) -> list[np.ndarray]:
    """Contours of the road surface inside the square of ``half_size_m`` around ``center``.

    Returns:
        Rings (Q, 2) in world coordinates: exteriors and holes alike, for even-odd filling.
    """
    res = RASTER_RES_M
    ox, oy = city.raster_origin
    c0 = max(int((center[0] - half_size_m - ox) / res), 0)
    r0 = max(int((center[1] - half_size_m - oy) / res), 0)
    c1 = min(int((center[0] + half_size_m - ox) / res) + 1, city.raster.shape[1])
    r1 = min(int((center[1] + half_size_m - oy) / res) + 1, city.raster.shape[0])
    if c1 <= c0 or r1 <= r0:
        return []
    # a zero border closes contours at the crop edge, clipping the surface to the crop
    crop = cv2.copyMakeBorder(city.raster[r0:r1, c0:c1], 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    contours, _ = cv2.findContours(crop, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    rings = []
    for cnt in contours:
        cnt = cv2.approxPolyDP(cnt, 1.0, True).reshape(-1, 2)
        if len(cnt) < 3 or cv2.contourArea(cnt.astype(np.float32)) < 8.0:
            continue
        world = (cnt - 1 + np.array([c0, r0])) * res + np.array([ox, oy])
        rings.append(world)
    # contour order from OpenCV is deterministic; sort anyway so the map does not depend on it
    rings.sort(key=lambda r: (float(r[:, 0].min()), float(r[:, 1].min()), len(r)))
    return rings


def path_graph(city: CityMap, center: np.ndarray, half_size_m: float) -> tuple[pb.PathGraph, list[int]]:
    """The Shifts ``PathGraph`` of the square crop around ``center``.

    Lanes and crosswalks that touch the crop are kept whole; road polygons are clipped.

    Returns:
        The path graph and the sorted ids of the traffic-light sections it refers to.
    """
    lo, hi = center - half_size_m, center + half_size_m
    graph = pb.PathGraph()
    used: set[int] = set()
    for i in np.nonzero(_in_box(city.lane_box, lo, hi))[0]:
        lane = graph.lanes.add()
        for x, y in city.lane_centers[i]:
            v = lane.centers.add()
            v.x, v.y = float(x), float(y)
        lane.max_velocity = float(city.lane_speed[i])
        lane.gives_way_to_some_lane = bool(city.lane_gives_way[i])
        if city.lane_section[i]:
            lane.traffic_light_section_ids.main_section_id = int(city.lane_section[i])
            used.add(int(city.lane_section[i]))
    for i in np.nonzero(_in_box(city.crosswalk_box, lo, hi))[0]:
        cw = graph.crosswalks.add()
        _set_points(cw.geometry, city.crosswalks[i])
        sid = int(city.crosswalk_section[i])
        if sid:
            used.add(sid)
            # pedestrians may cross with priority on their green and must not on red
            for state, movement in ((pb.STATE_GREEN, pb.MOVEMENT_ALLOWED_WITH_PRIORITY),
                                    (pb.STATE_RED, pb.MOVEMENT_FORBIDDEN)):
                rule = cw.control_rules.add()
                sec = rule.sections.add()
                sec.id, sec.state = sid, state
                rule.movement_type = movement
    for ring in road_polygons(city, center, half_size_m):
        _set_points(graph.road_polygons.add().geometry, ring)
    return graph, sorted(used)
