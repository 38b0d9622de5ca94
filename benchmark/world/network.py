"""Road networks: a district becomes a SUMO ``.net.xml``.

Grid, arterial, radial, organic and sparse layouts come from ``netgenerate``, which also writes the
network as plain node/edge/connection XML; roundabout districts are written as plain XML directly
(netgenerate cannot make them). The plain network is then transformed and rebuilt by ``netconvert``:

- rotated as a whole by the district's angle (netgenerate only makes axis-aligned grids);
- organic streets bent sideways by a seeded bulge (curved roads, junction angles off the chords);
- each junction of three or more streets keeps the district's dominant control with probability
  ``control_purity`` and otherwise draws its control from the city's mix (signals, priority, all-way
  stops and right-before-left side by side).

All junction shapes use fine internal-lane detail so that turning paths are smooth curves. Traffic
lights get seeded random offsets: SUMO starts every light at offset 0, which would switch a whole
district in lock-step.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from benchmark.io import atomic_write_text
from benchmark.world.cities import CityStyle
from benchmark.world.districts import District, RoundaboutGrid
from benchmark.world.sumo_tools import binary, run_checked
from benchmark.world.weather import draw_name

NET_FILE = "city.net.xml"
PLAIN = "plain"  # prefix of the plain XML files

_DETAIL = (
    "--junctions.internal-link-detail", "8",
    "--junctions.corner-detail", "5",
    "--no-turnarounds",
    "--no-warnings",
)
# pedestrians guessed; fast suburban roads get sidewalks too
_PEDESTRIANS = (
    "--sidewalks.guess", "--sidewalks.guess.max-speed", "25",
    "--crossings.guess", "--crossings.guess.speed-threshold", "25",
)


def _street_options(d: District) -> list[str]:
    opts = [
        "--default.lanenumber", str(d.lanes),
        "--default.speed", f"{d.speed_limit_ms}",
        "--default.lanewidth", f"{d.lane_width_m}",
        "--default.junctions.type", d.control,
    ]
    if d.turn_pocket_m > 0:
        opts += ["--turn-lanes", "1", "--turn-lanes.length", f"{d.turn_pocket_m}"]
    return opts


def _tls_options(d: District) -> list[str]:
    return ["--tls.layout", "opposites", "--tls.cycle.time", str(d.tls_cycle_s)]


def build_network(district: District, style: CityStyle, seed: int, out_dir: Path) -> Path:
    """Build the road network of ``district`` into ``out_dir``.

    Args:
        district: the district.
        style: its city (the junction control mix).
        seed: seeds netgenerate's random layouts, the bends, the controls and the light offsets.
        out_dir: an existing, empty working folder.

    Returns:
        Path of the ``.net.xml`` file.
    """
    rng = np.random.default_rng(seed)
    if district.roundabouts is not None:
        _write_roundabout_plain(district, district.roundabouts, out_dir)
        extra = ["--roundabouts.guess", *_PEDESTRIANS, *_street_options(district)]
        has_connections = False
    else:
        run_checked(
            [binary("netgenerate"), *district.layout_args, *_DETAIL, *_PEDESTRIANS, *_street_options(district),
             *(["--random-lanenumber"] if district.random_lanes else []),
             *_tls_options(district), "--seed", str(seed), "-o", "generated.net.xml", "--plain-output-prefix", PLAIN],
            out_dir, f"netgenerate for district {district.name}",
        )
        extra = []
        has_connections = True
    transform_plain(out_dir, district, style, rng, keep_shapes=not has_connections)
    args = [binary("netconvert"), "-n", f"{PLAIN}.nod.xml", "-e", f"{PLAIN}.edg.xml"]
    if has_connections:
        args += ["-x", f"{PLAIN}.con.xml"]
    args += [*_DETAIL, *_tls_options(district), *extra, "--seed", str(seed), "-o", NET_FILE]
    if district.lefthand:
        args.append("--lefthand")
    run_checked(args, out_dir, f"netconvert for district {district.name}")
    net = out_dir / NET_FILE
    (out_dir / "generated.net.xml").unlink(missing_ok=True)  # netgenerate's own build, superseded
    randomise_tls_offsets(net, rng)
    return net


def _xy(text: str) -> np.ndarray:
    return np.array([[float(v) for v in p.split(",")[:2]] for p in text.split()], dtype=np.float64).reshape(-1, 2)


def _fmt(points: np.ndarray) -> str:
    return " ".join(f"{x:.2f},{y:.2f}" for x, y in points)


def _bend(points: np.ndarray, a: np.ndarray, b: np.ndarray, bulge: float) -> np.ndarray:
    """``points`` of a street from ``a`` to ``b`` displaced sideways by ``bulge * |ab| * sin(pi u)``."""
    chord = b - a
    length = float(np.hypot(*chord))
    if length < 1.0:
        return points
    if len(points) < 9:  # resample so that the bend is a smooth arc
        t = np.linspace(0.0, 1.0, 9)[:, None]
        points = points[0] + t * (points[-1] - points[0]) if len(points) == 2 else points
    u = np.clip(((points - a) @ chord) / length**2, 0.0, 1.0)
    normal = np.array([-chord[1], chord[0]]) / length
    return points + (bulge * length * np.sin(np.pi * u))[:, None] * normal


def transform_plain(folder: Path, district: District, style: CityStyle, rng: np.random.Generator,
                    keep_shapes: bool) -> None:
    """Rotate, bend and re-control the plain network ``folder/plain.*.xml`` in place.

    Nodes and edge shapes are rotated by ``district.rotation_deg`` about the nodes' centroid. Shapes
    that netgenerate wrote are dropped: they are its lane-offset geometry, which netconvert would
    offset a second time (its streets are straight from node to node).
    Streets longer than 40 m of an organic district bend by a bulge drawn uniformly in
    [-curve, curve] per street (both directions alike). Crossing outlines are dropped so that
    netconvert recomputes them on the new geometry; traffic-light programs are recomputed too.
    """
    nod_file, edg_file, con_file = (folder / f"{PLAIN}.{k}.xml" for k in ("nod", "edg", "con"))
    nodes = ET.parse(nod_file)
    edges = ET.parse(edg_file)
    node_els = [n for n in nodes.getroot().iter("node")]
    xy = {n.get("id", ""): np.array([float(n.get("x", "0")), float(n.get("y", "0"))]) for n in node_els}
    centre = np.mean(list(xy.values()), axis=0) if xy else np.zeros(2)
    a = math.radians(district.rotation_deg)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])

    def turn(p: np.ndarray) -> np.ndarray:
        return (p - centre) @ rot.T + centre

    edge_els = list(edges.getroot().iter("edge"))
    new_xy = {k: turn(p) for k, p in xy.items()}
    _move_nodes(node_els, new_xy, turn, _neighbours(xy, edge_els), keep_shapes, district, style, rng)
    _move_edges(edge_els, xy, new_xy, turn, keep_shapes, district, rng)
    nodes.write(nod_file, encoding="UTF-8", xml_declaration=True)
    edges.write(edg_file, encoding="UTF-8", xml_declaration=True)
    if con_file.exists():
        cons = ET.parse(con_file)
        for c in cons.getroot().iter("crossing"):
            c.attrib.pop("outlineShape", None)
            c.attrib.pop("shape", None)
        cons.write(con_file, encoding="UTF-8", xml_declaration=True)


def _neighbours(xy: dict[str, np.ndarray], edge_els: list[ET.Element]) -> dict[str, set[str]]:
    """Node id -> the nodes an edge joins it to (either direction)."""
    neighbours: dict[str, set[str]] = {k: set() for k in xy}
    for e in edge_els:
        f, t = e.get("from", ""), e.get("to", "")
        if f in neighbours and t in neighbours:
            neighbours[f].add(t)
            neighbours[t].add(f)
    return neighbours


def _move_nodes(node_els: list[ET.Element], new_xy: dict[str, np.ndarray], turn, neighbours: dict[str, set[str]],
                keep_shapes: bool, district: District, style: CityStyle, rng: np.random.Generator) -> None:
    """Writes the rotated positions and shapes of the nodes; re-controls every junction of three or more
    streets (the district's control with probability ``control_purity``, else one drawn from the city's)."""
    for n in node_els:
        p = new_xy[n.get("id", "")]
        n.set("x", f"{p[0]:.2f}")
        n.set("y", f"{p[1]:.2f}")
        if "shape" in n.attrib:
            n.set("shape", _fmt(turn(_xy(n.get("shape", "")))))
        # a roundabout's ring keeps its right of way: only netgenerate's junctions are re-controlled
        if not keep_shapes and len(neighbours[n.get("id", "")]) >= 3 and n.get("type") != "dead_end":
            control = district.control if rng.random() < district.control_purity else draw_name(rng, style.controls)
            n.set("type", control)
            n.attrib.pop("tl", None)
            n.attrib.pop("tlType", None)


def _move_edges(edge_els: list[ET.Element], xy: dict[str, np.ndarray], new_xy: dict[str, np.ndarray], turn,
                keep_shapes: bool, district: District, rng: np.random.Generator) -> None:
    """Writes the rotated (and, in an organic district, bent) shape of every edge that needs one."""
    bulges: dict[tuple[str, str], float] = {}
    if district.curve > 0:
        for key in sorted({tuple(sorted((e.get("from", ""), e.get("to", "")))) for e in edge_els}):
            bulges[key] = float(rng.uniform(-district.curve, district.curve))  # type: ignore[index]
    for e in edge_els:
        f, t = e.get("from", ""), e.get("to", "")
        if not keep_shapes:
            e.attrib.pop("shape", None)
        shape = _xy(e.get("shape", "")) if e.get("shape") else np.stack([xy[f], xy[t]])
        shape = turn(shape)
        key = (min(f, t), max(f, t))
        if key in bulges and float(np.hypot(*(new_xy[t] - new_xy[f]))) > 40.0:
            # one displacement field per street, oriented by its sorted ends, so both directions bend alike
            lo, hi = new_xy[key[0]], new_xy[key[1]]
            shape = _bend(shape, lo, hi, bulges[key])
        if e.get("shape") or key in bulges:
            e.set("shape", _fmt(shape))


def _ring_points(cx: float, cy: float, r: float, a0: float, a1: float, n: int = 8) -> str:
    angles = np.linspace(a0, a1, n)
    return " ".join(f"{cx + r * math.cos(a):.2f},{cy + r * math.sin(a):.2f}" for a in angles)


def _write_roundabout_plain(d: District, g: RoundaboutGrid, out_dir: Path) -> None:
    """Write nodes/edges: a one-way counter-clockwise ring per grid point, two-way arms between."""
    nodes: list[str] = []
    edges: list[str] = []
    quarter = math.pi / 2
    sides = ("E", "N", "W", "S")  # ring nodes at angles 0, 90, 180, 270 degrees
    ring_speed = min(d.speed_limit_ms, 8.33)
    for i in range(g.nodes_x):
        for j in range(g.nodes_y):
            cx, cy = i * g.spacing_m, j * g.spacing_m
            for k, side in enumerate(sides):
                x, y = cx + g.radius_m * math.cos(k * quarter), cy + g.radius_m * math.sin(k * quarter)
                nodes.append(f'<node id="r{i}_{j}{side}" x="{x:.2f}" y="{y:.2f}" type="priority"/>')
            for k, side in enumerate(sides):
                nxt = sides[(k + 1) % 4]
                shape = _ring_points(cx, cy, g.radius_m, k * quarter, (k + 1) * quarter)
                edges.append(
                    f'<edge id="ring{i}_{j}{side}" from="r{i}_{j}{side}" to="r{i}_{j}{nxt}" numLanes="1" '
                    f'speed="{ring_speed}" priority="10" shape="{shape}"/>'
                )

    def arm(a: str, b: str, name: str) -> None:
        for src, dst, suffix in ((a, b, "f"), (b, a, "b")):
            edges.append(
                f'<edge id="{name}{suffix}" from="{src}" to="{dst}" numLanes="{d.lanes}" '
                f'speed="{d.speed_limit_ms}" priority="5"/>'
            )

    for i in range(g.nodes_x):
        for j in range(g.nodes_y):
            if i + 1 < g.nodes_x:
                arm(f"r{i}_{j}E", f"r{i + 1}_{j}W", f"h{i}_{j}")
            if j + 1 < g.nodes_y:
                arm(f"r{i}_{j}N", f"r{i}_{j + 1}S", f"v{i}_{j}")
    far_x = (g.nodes_x - 1) * g.spacing_m + g.radius_m + g.attach_m
    far_y = (g.nodes_y - 1) * g.spacing_m + g.radius_m + g.attach_m
    near = -(g.radius_m + g.attach_m)
    for j in range(g.nodes_y):
        y = j * g.spacing_m
        nodes += [f'<node id="fw{j}" x="{near:.2f}" y="{y:.2f}" type="priority"/>',
                  f'<node id="fe{j}" x="{far_x:.2f}" y="{y:.2f}" type="priority"/>']
        arm(f"fw{j}", f"r0_{j}W", f"bw{j}")
        arm(f"r{g.nodes_x - 1}_{j}E", f"fe{j}", f"be{j}")
    for i in range(g.nodes_x):
        x = i * g.spacing_m
        nodes += [f'<node id="fs{i}" x="{x:.2f}" y="{near:.2f}" type="priority"/>',
                  f'<node id="fn{i}" x="{x:.2f}" y="{far_y:.2f}" type="priority"/>']
        arm(f"fs{i}", f"r{i}_0S", f"bs{i}")
        arm(f"r{i}_{g.nodes_y - 1}N", f"fn{i}", f"bn{i}")
    atomic_write_text(out_dir / f"{PLAIN}.nod.xml", "<nodes>\n" + "\n".join(nodes) + "\n</nodes>\n")
    atomic_write_text(out_dir / f"{PLAIN}.edg.xml", "<edges>\n" + "\n".join(edges) + "\n</edges>\n")


_TL_BLOCK = re.compile(r"(<tlLogic [^>]*?offset=\")([^\"]*)(\"[^>]*>)(.*?)</tlLogic>", re.S)
_DURATION = re.compile(r'duration="([0-9.]+)"')


def randomise_tls_offsets(net: Path, rng: np.random.Generator) -> int:
    """Give every traffic light of ``net`` a uniform random offset in [0, cycle).

    Returns:
        The number of traffic lights rewritten.
    """
    text = net.read_text(encoding="utf-8")
    count = 0

    def repl(m: re.Match[str]) -> str:
        nonlocal count
        cycle = sum(float(d) for d in _DURATION.findall(m.group(4)))
        count += 1
        offset = int(rng.integers(0, max(int(cycle), 1)))
        return f"{m.group(1)}{offset}{m.group(3)}{m.group(4)}</tlLogic>"

    atomic_write_text(net, _TL_BLOCK.sub(repl, text))
    return count
