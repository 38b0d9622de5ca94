"""Districts: one concrete road network drawn from a city style.

A district fixes everything a network build needs: the layout family and its netgenerate options
(or roundabout geometry), the dominant junction control, lanes, width, speed limit, turn pockets,
the orientation of the whole network, the curvature of organic streets, the traffic density, and the
map offset that makes coordinates look like map coordinates. The offset is drawn from the same range
for every city, so positions carry no city. Drawing is a pure function of the style, the district's
index and the seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.world.cities import CityStyle
from benchmark.world.weather import draw_name

ORIGIN_RANGE_M = (4000.0, 46000.0)  # every city's districts are placed in the same square


@dataclass(frozen=True)
class RoundaboutGrid:
    """Geometry of a district of roundabouts, written as plain node/edge XML for netconvert.

    Attributes:
        nodes_x, nodes_y: roundabouts per row and column.
        spacing_m: distance between neighbouring roundabout centres.
        radius_m: radius of each one-way ring.
        attach_m: length of the arms that leave the district at its border.
    """

    nodes_x: int
    nodes_y: int
    spacing_m: float
    radius_m: float
    attach_m: float


@dataclass(frozen=True)
class District:
    """One road network of a city.

    Attributes:
        track: the city style's name (a Shifts track name, or a ladder variant such as ``TelAviv-severe``).
        index: the district's number within its city.
        family: layout family (:data:`benchmark.world.cities.FAMILIES`).
        layout_args: netgenerate options of the layout (empty for roundabouts).
        roundabouts: geometry of a roundabout district.
        control: dominant SUMO junction type.
        control_purity: chance that a junction keeps the dominant control.
        lanes: lanes per direction (the maximum when ``random_lanes``).
        random_lanes: each street draws its lane count from 1..lanes.
        lane_width_m, speed_limit_ms: defaults of every street.
        turn_pocket_m: left-turn pocket length before junctions (0 for none).
        tls_cycle_s: traffic-light cycle time.
        rotation_deg: counter-clockwise rotation of the whole network.
        curve: largest sideways bulge of a street as a share of its length (0 for straight).
        vehicles_per_km_h: traffic density of the district's runs.
        origin_m: offset added to SUMO coordinates.
        lefthand: left-hand traffic.
    """

    track: str
    index: int
    family: str
    layout_args: tuple[str, ...]
    roundabouts: RoundaboutGrid | None
    control: str
    control_purity: float
    lanes: int
    random_lanes: bool
    lane_width_m: float
    speed_limit_ms: float
    turn_pocket_m: float
    tls_cycle_s: int
    rotation_deg: float
    curve: float
    vehicles_per_km_h: float
    origin_m: tuple[float, float]
    lefthand: bool = False

    @property
    def name(self) -> str:
        """File-name-safe name, unique across cities: ``<track>-<index>``."""
        return f"{self.track}-{self.index:02d}"


def _u(rng: np.random.Generator, r: tuple[float, float]) -> float:
    return float(rng.uniform(r[0], r[1]))


def _i(rng: np.random.Generator, r: tuple[int, int]) -> int:
    return int(rng.integers(r[0], r[1] + 1))


def _layout(style: CityStyle, family: str, rng: np.random.Generator) -> tuple[tuple[str, ...], RoundaboutGrid | None]:
    g = style.geometry
    if family in ("grid", "arterial"):
        block = g.arterial_block_m if family == "arterial" else g.block_m
        n = (2, 4) if family == "arterial" else g.grid_junctions
        perturb = _u(rng, g.perturb_m)
        args = ("--grid", "--grid.x-number", str(_i(rng, n)), "--grid.y-number", str(_i(rng, n)),
                "--grid.x-length", f"{_u(rng, block):.1f}", "--grid.y-length", f"{_u(rng, block):.1f}",
                "--grid.attach-length", f"{_u(rng, (60.0, 110.0)):.1f}")
        if perturb >= 1.0:
            args += ("--perturb-x", f"{perturb:.1f}", "--perturb-y", f"{perturb:.1f}")
        return args, None
    if family == "radial":
        args = ("--spider", "--spider.arm-number", str(_i(rng, g.radial_arms)),
                "--spider.circle-number", str(_i(rng, g.radial_rings)),
                "--spider.space-radius", f"{_u(rng, g.radial_spacing_m):.1f}", "--spider.attach-length", "80")
        if rng.random() < 0.5:
            args += ("--spider.omit-center",)
        return args, None
    if family == "organic":
        lo, hi = g.organic_distance_m
        d_min = _u(rng, (lo, lo + 0.4 * (hi - lo)))
        return ("--rand", "--rand.iterations", str(_i(rng, (40, 80))), "--rand.min-distance", f"{d_min:.1f}",
                "--rand.max-distance", f"{_u(rng, (max(d_min + 30.0, hi - 0.3 * (hi - lo)), hi)):.1f}",
                "--rand.min-angle", f"{_u(rng, g.organic_min_angle_deg):.1f}"), None
    if family == "sparse":
        return ("--rand", "--rand.grid", "--rand.iterations", str(_i(rng, (40, 70))),
                "--rand.min-distance", f"{_u(rng, g.block_m):.1f}",
                "--rand.connectivity", f"{_u(rng, g.connectivity):.2f}", "--bidi-probability", "1",
                "--perturb-x", f"{_u(rng, g.perturb_m):.1f}", "--perturb-y", f"{_u(rng, g.perturb_m):.1f}"), None
    if family == "roundabouts":
        return (), RoundaboutGrid(nodes_x=_i(rng, g.roundabout_count), nodes_y=_i(rng, g.roundabout_count),
                                  spacing_m=_u(rng, g.roundabout_spacing_m), radius_m=_u(rng, g.roundabout_radius_m),
                                  attach_m=_u(rng, (70.0, 110.0)))
    raise ValueError(f"unknown layout family {family!r}")


def draw_district(style: CityStyle, index: int, rng: np.random.Generator) -> District:
    """Draw district ``index`` of ``style`` from its own generator ``rng``.

    Returns:
        The district; every parameter is uniform over the style's range unless said otherwise.
    """
    family = draw_name(rng, style.families)
    layout_args, roundabouts = _layout(style, family, rng)
    arterial = family == "arterial"
    lanes = _i(rng, style.arterial_lanes if arterial else style.lanes)
    speed_kmh = 5.0 * round(_u(rng, style.arterial_speed_kmh if arterial else style.speed_kmh) / 5.0)
    pocket = _u(rng, style.turn_pocket_m) if family in ("grid", "arterial") else 0.0
    cycle = style.tls_cycle_s
    return District(
        track=style.name,
        index=index,
        family=family,
        layout_args=layout_args,
        roundabouts=roundabouts,
        # a roundabout district's rings have right of way whatever the city's mix
        control="priority" if family == "roundabouts" else draw_name(rng, style.controls),
        control_purity=style.control_purity,
        lanes=lanes,
        # netgenerate draws random lane counts; the roundabout builder keeps them fixed
        random_lanes=bool(rng.random() < style.random_lanes_share) and lanes > 1 and family != "roundabouts",
        lane_width_m=round(_u(rng, style.lane_width_m), 2),
        speed_limit_ms=round(speed_kmh / 3.6, 2),
        turn_pocket_m=round(pocket, 1) if pocket >= 15.0 else 0.0,
        tls_cycle_s=int(5 * round(rng.integers(cycle[0], cycle[1] + 1) / 5)),
        rotation_deg=round(_u(rng, (0.0, 360.0)), 2),
        curve=round(_u(rng, style.geometry.curve), 3) if family == "organic" else 0.0,
        vehicles_per_km_h=round(_u(rng, style.vehicles_per_km_h), 1),
        origin_m=(round(_u(rng, ORIGIN_RANGE_M), 1), round(_u(rng, ORIGIN_RANGE_M), 1)),
        lefthand=style.lefthand,
    )
