"""Road networks: a city style becomes a SUMO ``.net.xml``.

Grid, radial and irregular layouts come from ``netgenerate``; roundabout cities are written as plain
node/edge XML and built by ``netconvert --roundabouts.guess`` (netgenerate cannot make them). All
junction shapes use fine internal-lane detail so that turning paths are smooth curves. Traffic lights
get seeded random offsets: netgenerate starts every light at offset 0, which would switch a whole
city in lock-step.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from benchmark.io import atomic_write_text
from benchmark.world.cities import CityStyle, RoundaboutGrid
from benchmark.world.sumo_tools import binary, run_checked

NET_FILE = "city.net.xml"

# smooth curved junction lanes, no U-turns (real requests rarely turn around), pedestrians guessed
_COMMON = (
    "--junctions.internal-link-detail", "8",
    "--junctions.corner-detail", "5",
    "--no-turnarounds",
    "--sidewalks.guess",
    "--sidewalks.guess.max-speed", "20",  # fast suburban roads get sidewalks too
    "--crossings.guess",
    "--crossings.guess.speed-threshold", "20",
    "--no-warnings",
)


def _style_options(style: CityStyle) -> list[str]:
    opts = [
        "--default.lanenumber", str(style.lanes),
        "--default.speed", f"{style.speed_limit_ms}",
        "--default.lanewidth", f"{style.lane_width_m}",
        "--default.junctions.type", style.junction_type,
    ]
    if style.random_lanes:
        opts.append("--random-lanenumber")
    if style.tls_cycle_s is not None:
        opts += ["--tls.cycle.time", str(style.tls_cycle_s)]
    if style.turn_pockets > 0:
        opts += ["--turn-lanes", "1", "--turn-lanes.length", f"{style.turn_pockets}"]
    if style.junction_type == "traffic_light":
        opts += ["--tls.layout", "opposites"]
    return opts


def build_network(style: CityStyle, seed: int, out_dir: Path) -> Path:
    """Build the road network of ``style`` into ``out_dir``.

    Args:
        style: the city.
        seed: seeds netgenerate's random layouts and the traffic-light offsets.
        out_dir: an existing, empty working folder.

    Returns:
        Path of the ``.net.xml`` file.
    """
    net = out_dir / NET_FILE
    if style.layout == "roundabouts":
        assert style.roundabouts is not None  # checked by CityStyle
        _write_roundabout_plain(style, style.roundabouts, out_dir)
        args = [
            binary("netconvert"), "-n", "nodes.nod.xml", "-e", "edges.edg.xml", "--roundabouts.guess",
            *_COMMON, *_style_options(style), "--seed", str(seed), "-o", NET_FILE,
        ]
        run_checked(args, out_dir, f"netconvert for {style.track}")
    else:
        args = [
            binary("netgenerate"), f"--{style.layout}", *style.layout_args, *_COMMON, *_style_options(style),
            "--seed", str(seed), "-o", NET_FILE,
        ]
        run_checked(args, out_dir, f"netgenerate for {style.track}")
    randomise_tls_offsets(net, np.random.default_rng(seed))
    return net


def _ring_points(cx: float, cy: float, r: float, a0: float, a1: float, n: int = 8) -> str:
    angles = np.linspace(a0, a1, n)
    return " ".join(f"{cx + r * math.cos(a):.2f},{cy + r * math.sin(a):.2f}" for a in angles)


def _write_roundabout_plain(style: CityStyle, g: RoundaboutGrid, out_dir: Path) -> None:
    """Write nodes/edges: a one-way counter-clockwise ring per grid point, two-way arms between."""
    nodes: list[str] = []
    edges: list[str] = []
    quarter = math.pi / 2
    sides = ("E", "N", "W", "S")  # ring nodes at angles 0, 90, 180, 270 degrees
    ring_speed = min(style.speed_limit_ms, 8.33)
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
                f'<edge id="{name}{suffix}" from="{src}" to="{dst}" numLanes="{style.lanes}" '
                f'speed="{style.speed_limit_ms}" priority="5"/>'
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
    atomic_write_text(out_dir / "nodes.nod.xml", "<nodes>\n" + "\n".join(nodes) + "\n</nodes>\n")
    atomic_write_text(out_dir / "edges.edg.xml", "<edges>\n" + "\n".join(edges) + "\n</edges>\n")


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
