"""City styles of the simulated benchmark: one per Shifts track tag, each a mixture of districts.

A city is not one road network but a distribution over them. Its style is data: which layout
families its districts are drawn from and in what proportions, the ranges of their geometry (block
sizes, junction angles, curvature, roundabout radii), the junction control mix, lane counts, widths
and speed limits, the traffic density, the fleet and the drivers' habits.
:func:`benchmark.world.districts.draw_district` draws one concrete district from a style;
:mod:`benchmark.world.network` builds it with SUMO.

Moscow (the in-distribution city, the only one in train) is large and varied: every family, every
control, random orientations. The shifted cities draw from the same families in other proportions,
with some parameters past Moscow's ranges (narrower or wider lanes, sharper angles, smaller
roundabouts, right-before-left junctions) and other fleets and drivers, so that the canonical Shifts
partition gives a shift of moderate size. ``docs/world.md`` documents the table; keep the two in step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from benchmark.errors import BenchmarkError

Range = tuple[float, float]

#: layout families a district can be drawn from (built in :mod:`benchmark.world.network`)
FAMILIES = ("grid", "arterial", "radial", "organic", "roundabouts", "sparse")
#: SUMO junction types a control mix can name
CONTROLS = ("traffic_light", "priority", "allway_stop", "right_before_left")


@dataclass(frozen=True)
class VehicleClass:
    """A kind of vehicle: its box and its engine.

    Attributes:
        name: vType id in SUMO and in the recorded FCD ``type`` column.
        vclass: SUMO vehicle class, which decides the lanes it may use.
        length_m, width_m, height_m: the box recorded as the track's ``dimensions``.
        accel_ms2, decel_ms2: comfortable acceleration and deceleration before weather and city scaling.
    """

    name: str
    vclass: str
    length_m: float
    width_m: float
    height_m: float
    accel_ms2: float
    decel_ms2: float


VEHICLE_CLASSES: dict[str, VehicleClass] = {
    v.name: v
    for v in (
        VehicleClass("car", "passenger", 4.5, 1.8, 1.5, 2.2, 3.8),
        VehicleClass("suv", "passenger", 5.0, 2.0, 1.8, 2.0, 3.6),
        VehicleClass("van", "delivery", 5.6, 2.1, 2.5, 1.6, 3.3),
        VehicleClass("truck", "truck", 8.5, 2.5, 3.4, 1.1, 2.8),
        VehicleClass("bus", "bus", 12.0, 2.55, 3.2, 1.0, 2.6),
    )
}


@dataclass(frozen=True)
class Geometry:
    """Ranges of the layout parameters a district draws uniformly from.

    Attributes:
        block_m: street length between junctions of grid and sparse districts.
        grid_junctions: junctions per side of a grid (each side drawn apart).
        arterial_block_m: street length between junctions of arterial districts.
        perturb_m: random displacement of grid junctions (irregular blocks, non-right angles).
        radial_arms: arms of a radial district.
        radial_rings: rings of a radial district.
        radial_spacing_m: distance between rings.
        organic_distance_m: shortest and longest street of an organic district.
        organic_min_angle_deg: smallest angle between two streets at an organic junction; the
            lower bound drawn for a district is between these two values.
        curve: largest sideways bulge of an organic street as a share of its length.
        roundabout_radius_m: ring radius.
        roundabout_spacing_m: distance between neighbouring roundabouts.
        roundabout_count: roundabouts per side of the grid of roundabouts.
        connectivity: chance that a sparse district's street continues at a junction (fewer
            continuations: more T-junctions and dead ends).
    """

    block_m: Range = (90.0, 200.0)
    grid_junctions: tuple[int, int] = (3, 6)
    arterial_block_m: Range = (180.0, 320.0)
    perturb_m: Range = (0.0, 18.0)
    radial_arms: tuple[int, int] = (4, 8)
    radial_rings: tuple[int, int] = (3, 5)
    radial_spacing_m: Range = (65.0, 110.0)
    organic_distance_m: Range = (60.0, 170.0)
    organic_min_angle_deg: Range = (45.0, 70.0)
    curve: Range = (0.0, 0.12)
    roundabout_radius_m: Range = (14.0, 24.0)
    roundabout_spacing_m: Range = (160.0, 240.0)
    roundabout_count: tuple[int, int] = (2, 4)
    connectivity: Range = (0.55, 0.8)


@dataclass(frozen=True)
class CityStyle:
    """One synthetic city: a distribution over districts and the people who drive in them.

    Attributes:
        track: the Shifts ``Track`` enum name written into every scene's tags.
        summary: one line for the documentation table.
        name: the style's key in :data:`CITIES` or :data:`LADDER_CITIES`; the track unless it is a
            variant of a city (the severe level of the shift ladder).
        families: probability of each layout family in :data:`FAMILIES`; sums to 1.
        controls: junction control mix (:data:`CONTROLS` with probabilities); a district draws its
            dominant control from it, and each of its junctions keeps that control with probability
            ``control_purity``, else draws again from the mix.
        control_purity: see ``controls``.
        lanes: lanes per direction of non-arterial streets (inclusive range, drawn per district).
        arterial_lanes: lanes per direction of arterial districts.
        random_lanes_share: share of districts whose streets draw their lane count from 1..lanes.
        lane_width_m: lane width, drawn per district.
        speed_kmh: speed limit of non-arterial districts, drawn per district (rounded to 5 km/h).
        arterial_speed_kmh: the same for arterial districts.
        turn_pocket_m: length of the extra left-turn lane before junctions of grid and arterial
            districts; drawn per district, a draw below 15 m means none.
        tls_cycle_s: traffic-light cycle time, drawn per district.
        geometry: ranges of the layout parameters.
        vehicles_per_km_h: randomTrips ``--insertion-density`` (vehicles per hour per km of lane),
            drawn per district; too high deadlocks right-before-left and all-way-stop districts.
        pedestrians_per_km_h: the same for pedestrians.
        fleet: probability of each :data:`VEHICLE_CLASSES` entry; sums to 1.
        speed_factor: mean desired speed as a multiple of the limit.
        speed_dev: spread of the desired speed between drivers (std of the factor).
        accel_scale: multiplies the fleet's accelerations (eager or calm drivers).
        tau_s: desired time headway.
        sigma: driver imperfection before weather.
        lefthand: traffic drives on the left (a severe shift, never in a canonical split).
    """

    track: str
    summary: str
    families: tuple[tuple[str, float], ...]
    controls: tuple[tuple[str, float], ...]
    lanes: tuple[int, int]
    arterial_lanes: tuple[int, int]
    lane_width_m: Range
    speed_kmh: Range
    arterial_speed_kmh: Range
    vehicles_per_km_h: Range
    pedestrians_per_km_h: float
    fleet: tuple[tuple[str, float], ...]
    speed_factor: float
    speed_dev: float
    accel_scale: float
    tau_s: float
    sigma: float
    control_purity: float = 0.7
    random_lanes_share: float = 0.2
    turn_pocket_m: Range = (0.0, 45.0)
    tls_cycle_s: tuple[int, int] = (60, 100)
    geometry: Geometry = field(default_factory=Geometry)
    lefthand: bool = False
    name: str = ""

    def __post_init__(self) -> None:
        if not self.name:
            object.__setattr__(self, "name", self.track)
        for what, table, known in (("fleet", self.fleet, VEHICLE_CLASSES), ("families", self.families, FAMILIES),
                                   ("controls", self.controls, CONTROLS)):
            total = sum(p for _, p in table)
            if abs(total - 1.0) > 1e-9:
                raise BenchmarkError(f"city {self.track}: {what} probabilities must sum to 1; got {total}")
            unknown = [name for name, _ in table if name not in known]
            if unknown:
                raise BenchmarkError(f"city {self.track}: unknown {what} {unknown}; known: {', '.join(known)}")


_MOSCOW_FLEET = (("car", 0.72), ("suv", 0.12), ("van", 0.08), ("truck", 0.03), ("bus", 0.05))

CITIES: dict[str, CityStyle] = {
    c.track: c
    for c in (
        CityStyle(
            track="Moscow",
            summary="large varied city: every family at random orientations, mostly signalised",
            families=(("grid", 0.25), ("arterial", 0.2), ("radial", 0.1), ("organic", 0.2),
                      ("roundabouts", 0.1), ("sparse", 0.15)),
            controls=(("traffic_light", 0.5), ("priority", 0.35), ("allway_stop", 0.15)),
            lanes=(1, 2),
            arterial_lanes=(2, 4),
            lane_width_m=(3.0, 3.75),
            speed_kmh=(30.0, 60.0),
            arterial_speed_kmh=(50.0, 80.0),
            vehicles_per_km_h=(110.0, 190.0),
            pedestrians_per_km_h=40.0,
            fleet=_MOSCOW_FLEET,
            speed_factor=1.0,
            speed_dev=0.08,
            accel_scale=1.0,
            tau_s=1.2,
            sigma=0.3,
        ),
        CityStyle(
            track="Skolkovo",
            summary="campus town: radial and curved organic districts, priority junctions, brisk drivers",
            families=(("grid", 0.1), ("arterial", 0.05), ("radial", 0.4), ("organic", 0.3),
                      ("roundabouts", 0.15), ("sparse", 0.0)),
            controls=(("traffic_light", 0.2), ("priority", 0.6), ("allway_stop", 0.2)),
            lanes=(1, 2),
            arterial_lanes=(2, 3),
            lane_width_m=(3.0, 3.5),
            speed_kmh=(30.0, 60.0),
            arterial_speed_kmh=(50.0, 70.0),
            vehicles_per_km_h=(90.0, 150.0),
            pedestrians_per_km_h=40.0,
            fleet=(("car", 0.70), ("suv", 0.15), ("van", 0.10), ("bus", 0.05)),
            speed_factor=1.12,
            speed_dev=0.12,
            accel_scale=1.15,
            tau_s=1.0,
            sigma=0.4,
            geometry=Geometry(curve=(0.05, 0.2), radial_spacing_m=(55.0, 100.0)),
        ),
        CityStyle(
            track="Innopolis",
            summary="new suburb: perturbed grids and sparse streets, all-way stops, fast wide roads",
            families=(("grid", 0.4), ("arterial", 0.15), ("radial", 0.0), ("organic", 0.1),
                      ("roundabouts", 0.0), ("sparse", 0.35)),
            controls=(("traffic_light", 0.1), ("priority", 0.3), ("allway_stop", 0.6)),
            lanes=(1, 2),
            arterial_lanes=(2, 3),
            lane_width_m=(3.4, 3.9),
            speed_kmh=(40.0, 70.0),
            arterial_speed_kmh=(60.0, 90.0),
            vehicles_per_km_h=(60.0, 110.0),
            pedestrians_per_km_h=20.0,
            fleet=(("car", 0.60), ("suv", 0.25), ("van", 0.10), ("truck", 0.05)),
            speed_factor=1.05,
            speed_dev=0.12,
            accel_scale=1.2,
            tau_s=1.1,
            sigma=0.4,
            random_lanes_share=0.5,
            geometry=Geometry(perturb_m=(5.0, 25.0), connectivity=(0.45, 0.7)),
        ),
        CityStyle(
            track="Modiin",
            summary="roundabout town: most districts grids of small roundabouts joined by arterials",
            families=(("grid", 0.1), ("arterial", 0.15), ("radial", 0.0), ("organic", 0.15),
                      ("roundabouts", 0.6), ("sparse", 0.0)),
            controls=(("traffic_light", 0.15), ("priority", 0.75), ("allway_stop", 0.1)),
            lanes=(1, 2),
            arterial_lanes=(2, 3),
            lane_width_m=(3.1, 3.5),
            speed_kmh=(40.0, 60.0),
            arterial_speed_kmh=(50.0, 80.0),
            vehicles_per_km_h=(100.0, 160.0),
            pedestrians_per_km_h=30.0,
            fleet=(("car", 0.74), ("suv", 0.14), ("van", 0.08), ("bus", 0.04)),
            speed_factor=1.05,
            speed_dev=0.10,
            accel_scale=1.1,
            tau_s=1.1,
            sigma=0.35,
            geometry=Geometry(roundabout_radius_m=(10.0, 20.0), roundabout_spacing_m=(130.0, 220.0)),
        ),
        CityStyle(
            track="AnnArbor",
            summary="US suburb: wide-lane grids and arterials, all-way stops, pickups, brisk starts",
            families=(("grid", 0.4), ("arterial", 0.3), ("radial", 0.0), ("organic", 0.05),
                      ("roundabouts", 0.0), ("sparse", 0.25)),
            controls=(("traffic_light", 0.3), ("priority", 0.2), ("allway_stop", 0.5)),
            lanes=(1, 2),
            arterial_lanes=(2, 4),
            lane_width_m=(3.6, 4.0),
            speed_kmh=(40.0, 70.0),
            arterial_speed_kmh=(50.0, 90.0),
            vehicles_per_km_h=(50.0, 100.0),
            pedestrians_per_km_h=15.0,
            fleet=(("car", 0.45), ("suv", 0.35), ("van", 0.10), ("truck", 0.07), ("bus", 0.03)),
            speed_factor=1.0,
            speed_dev=0.12,
            accel_scale=1.15,
            tau_s=1.3,
            sigma=0.4,
            random_lanes_share=0.4,
            geometry=Geometry(block_m=(120.0, 220.0), perturb_m=(0.0, 10.0)),
        ),
        CityStyle(
            track="TelAviv",
            summary="old town: sharp-angled organic streets, narrow lanes, right before left, impatient drivers",
            families=(("grid", 0.25), ("arterial", 0.05), ("radial", 0.0), ("organic", 0.5),
                      ("roundabouts", 0.2), ("sparse", 0.0)),
            controls=(("traffic_light", 0.2), ("priority", 0.3), ("right_before_left", 0.5)),
            lanes=(1, 1),
            arterial_lanes=(2, 3),
            lane_width_m=(2.8, 3.2),
            speed_kmh=(30.0, 50.0),
            arterial_speed_kmh=(50.0, 60.0),
            vehicles_per_km_h=(60.0, 110.0),
            pedestrians_per_km_h=80.0,
            fleet=(("car", 0.78), ("suv", 0.08), ("van", 0.10), ("bus", 0.04)),
            speed_factor=1.05,
            speed_dev=0.15,
            accel_scale=1.15,
            tau_s=0.9,
            sigma=0.5,
            geometry=Geometry(block_m=(60.0, 120.0), organic_distance_m=(50.0, 140.0),
                              organic_min_angle_deg=(25.0, 45.0), curve=(0.0, 0.15),
                              roundabout_radius_m=(10.0, 18.0)),
        ),
    )
}


# Cities only the shift-severity ladder visits: families, rules and drivers never seen in training.
LADDER_CITIES: dict[str, CityStyle] = {
    c.name: c
    for c in (
        CityStyle(
            track="TelAviv",
            name="TelAviv-severe",
            summary="left-hand traffic, very narrow lanes, tangled sharp-angled streets, right before left, "
                    "aggressive drivers",
            families=(("grid", 0.0), ("arterial", 0.0), ("radial", 0.0), ("organic", 0.7),
                      ("roundabouts", 0.3), ("sparse", 0.0)),
            controls=(("traffic_light", 0.0), ("priority", 0.2), ("allway_stop", 0.2), ("right_before_left", 0.6)),
            lanes=(1, 1),
            arterial_lanes=(2, 2),
            lane_width_m=(2.6, 2.9),
            speed_kmh=(30.0, 50.0),
            arterial_speed_kmh=(50.0, 50.0),
            vehicles_per_km_h=(60.0, 100.0),
            pedestrians_per_km_h=100.0,
            fleet=(("car", 0.70), ("suv", 0.05), ("van", 0.15), ("truck", 0.05), ("bus", 0.05)),
            speed_factor=1.25,
            speed_dev=0.2,
            accel_scale=1.5,
            tau_s=0.7,
            sigma=0.6,
            lefthand=True,
            geometry=Geometry(organic_distance_m=(40.0, 110.0), organic_min_angle_deg=(15.0, 30.0),
                              curve=(0.1, 0.25), roundabout_radius_m=(8.0, 12.0)),
        ),
    )
}


def city(name: str) -> CityStyle:
    """The style called ``name`` (a track, or a ladder variant), raising with the known names otherwise."""
    found = CITIES.get(name) or LADDER_CITIES.get(name)
    if found is None:
        raise BenchmarkError(f"unknown city {name!r}; known: {', '.join([*CITIES, *LADDER_CITIES])}")
    return found
