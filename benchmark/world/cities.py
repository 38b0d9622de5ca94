"""City styles of the simulated benchmark: one per Shifts track tag.

Each style is data: the road-network recipe (layout and its geometry options), the junction control,
lane counts, widths and speed limits, the traffic density, the vehicle fleet and the drivers' habits.
:mod:`benchmark.world.network` turns a style into a SUMO network; :mod:`benchmark.world.demand` into
vehicle types and trips. Moscow is the in-distribution city (the only one in train); the others are
shifted in road geometry, rules and behaviour, so the canonical Shifts partition applies unchanged.
The table is documented in ``docs/world.md``; keep the two in step.
"""

from __future__ import annotations

from dataclasses import dataclass

from benchmark.errors import BenchmarkError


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
class RoundaboutGrid:
    """Geometry of a city of roundabouts, written as plain node/edge XML for netconvert.

    Attributes:
        nodes_x, nodes_y: roundabouts per row and column.
        spacing_m: distance between neighbouring roundabout centres.
        radius_m: radius of each one-way ring.
        attach_m: length of the arms that leave the city at its border.
    """

    nodes_x: int
    nodes_y: int
    spacing_m: float
    radius_m: float
    attach_m: float


@dataclass(frozen=True)
class CityStyle:
    """One synthetic city.

    Attributes:
        track: the Shifts ``Track`` enum name written into every scene's tags.
        summary: one line for the documentation table.
        layout: ``"grid"``, ``"spider"`` or ``"rand"`` (built by netgenerate) or ``"roundabouts"``.
        layout_args: netgenerate options that fix the layout's size and shape.
        roundabouts: geometry when ``layout == "roundabouts"``.
        junction_type: default SUMO junction type (control rule at intersections).
        lanes: lanes per direction (the maximum when ``random_lanes``).
        random_lanes: draw each road's lane count from 1..lanes.
        lane_width_m: default lane width.
        speed_limit_ms: default speed limit.
        tls_cycle_s: traffic-light cycle time; ``None`` keeps netconvert's default.
        turn_pockets: extra left-turn lanes of this length before signalised junctions (0 for none).
        vehicles_per_km_h: randomTrips ``--insertion-density`` (vehicles per hour per km of lane);
            too high deadlocks right-before-left towns and turns all-way-stop towns into creeping
            queues within minutes.
        pedestrians_per_km_h: the same for pedestrians.
        fleet: probability of each :data:`VEHICLE_CLASSES` entry; sums to 1.
        speed_factor: mean desired speed as a multiple of the limit.
        speed_dev: spread of the desired speed between drivers (std of the factor).
        accel_scale: multiplies the fleet's accelerations (eager or calm drivers).
        tau_s: desired time headway.
        sigma: driver imperfection before weather.
        origin_m: offset added to SUMO coordinates so positions look like map coordinates (~1e4 m).
    """

    track: str
    summary: str
    layout: str
    layout_args: tuple[str, ...]
    junction_type: str
    lanes: int
    lane_width_m: float
    speed_limit_ms: float
    vehicles_per_km_h: float
    pedestrians_per_km_h: float
    fleet: tuple[tuple[str, float], ...]
    speed_factor: float
    speed_dev: float
    accel_scale: float
    tau_s: float
    sigma: float
    origin_m: tuple[float, float]
    random_lanes: bool = False
    tls_cycle_s: int | None = None
    turn_pockets: float = 0.0
    roundabouts: RoundaboutGrid | None = None

    def __post_init__(self) -> None:
        total = sum(p for _, p in self.fleet)
        if abs(total - 1.0) > 1e-9:
            raise BenchmarkError(f"city {self.track}: fleet probabilities must sum to 1; got {total}")
        unknown = [name for name, _ in self.fleet if name not in VEHICLE_CLASSES]
        if unknown:
            raise BenchmarkError(f"city {self.track}: unknown vehicle classes {unknown}")
        if (self.layout == "roundabouts") != (self.roundabouts is not None):
            raise BenchmarkError(f"city {self.track}: roundabout geometry goes with layout 'roundabouts' only")


CITIES: dict[str, CityStyle] = {
    c.track: c
    for c in (
        CityStyle(
            track="Moscow",
            summary="signalised grid of two-lane avenues with left-turn pockets",
            layout="grid",
            layout_args=("--grid.number", "6", "--grid.length", "150", "--grid.attach-length", "80"),
            junction_type="traffic_light",
            lanes=2,
            lane_width_m=3.5,
            speed_limit_ms=13.89,
            tls_cycle_s=80,
            turn_pockets=30.0,
            vehicles_per_km_h=180.0,
            pedestrians_per_km_h=40.0,
            fleet=(("car", 0.72), ("suv", 0.12), ("van", 0.08), ("truck", 0.03), ("bus", 0.05)),
            speed_factor=1.0,
            speed_dev=0.08,
            accel_scale=1.0,
            tau_s=1.2,
            sigma=0.3,
            origin_m=(12000.0, 8000.0),
        ),
        CityStyle(
            track="Skolkovo",
            summary="radial ring city, single lanes, priority junctions on curved rings",
            layout="spider",
            layout_args=(
                "--spider.arm-number", "7", "--spider.circle-number", "5", "--spider.space-radius", "75",
                "--spider.omit-center", "--spider.attach-length", "80",
            ),
            junction_type="priority",
            lanes=1,
            lane_width_m=3.25,
            speed_limit_ms=13.89,
            vehicles_per_km_h=110.0,
            pedestrians_per_km_h=40.0,
            fleet=(("car", 0.70), ("suv", 0.15), ("van", 0.10), ("bus", 0.05)),
            speed_factor=1.25,
            speed_dev=0.12,
            accel_scale=1.15,
            tau_s=1.0,
            sigma=0.4,
            origin_m=(31000.0, 14000.0),
        ),
        CityStyle(
            track="Innopolis",
            summary="perturbed suburban grid with all-way stops and 1-2 lanes, fast roads",
            layout="rand",
            layout_args=(
                "--rand.grid", "--rand.iterations", "60", "--rand.min-distance", "120", "--bidi-probability", "1",
                "--perturb-x", "15", "--perturb-y", "15",
            ),
            junction_type="allway_stop",
            lanes=2,
            random_lanes=True,
            lane_width_m=3.6,
            speed_limit_ms=16.67,
            vehicles_per_km_h=60.0,
            pedestrians_per_km_h=20.0,
            fleet=(("car", 0.60), ("suv", 0.25), ("van", 0.10), ("truck", 0.05)),
            speed_factor=1.05,
            speed_dev=0.12,
            accel_scale=1.2,
            tau_s=1.1,
            sigma=0.4,
            origin_m=(20500.0, 41000.0),
        ),
        CityStyle(
            track="Modiin",
            summary="grid of single-lane roundabouts joined by two-lane arterials",
            layout="roundabouts",
            layout_args=(),
            roundabouts=RoundaboutGrid(nodes_x=4, nodes_y=4, spacing_m=220.0, radius_m=18.0, attach_m=100.0),
            junction_type="priority",
            lanes=2,
            lane_width_m=3.3,
            speed_limit_ms=13.89,
            vehicles_per_km_h=140.0,
            pedestrians_per_km_h=30.0,
            fleet=(("car", 0.74), ("suv", 0.14), ("van", 0.08), ("bus", 0.04)),
            speed_factor=1.05,
            speed_dev=0.10,
            accel_scale=1.1,
            tau_s=1.1,
            sigma=0.35,
            origin_m=(18000.0, 26000.0),
        ),
        CityStyle(
            track="AnnArbor",
            summary="wide-lane suburban grid with all-way stops, pickups and fast arterials",
            layout="rand",
            layout_args=(
                "--rand.grid", "--rand.iterations", "70", "--rand.min-distance", "140", "--bidi-probability", "1",
                "--perturb-x", "10", "--perturb-y", "10",
            ),
            junction_type="allway_stop",
            lanes=2,
            random_lanes=True,
            lane_width_m=3.7,
            speed_limit_ms=17.88,
            vehicles_per_km_h=50.0,
            pedestrians_per_km_h=15.0,
            fleet=(("car", 0.45), ("suv", 0.35), ("van", 0.10), ("truck", 0.07), ("bus", 0.03)),
            speed_factor=1.15,
            speed_dev=0.12,
            accel_scale=1.35,
            tau_s=1.3,
            sigma=0.4,
            origin_m=(27500.0, 9500.0),
        ),
        CityStyle(
            track="TelAviv",
            summary="irregular old town, narrow single lanes, right-before-left everywhere",
            layout="rand",
            layout_args=(
                "--rand.iterations", "70", "--rand.min-distance", "70", "--rand.max-distance", "160",
                "--rand.min-angle", "40",
            ),
            junction_type="right_before_left",
            lanes=1,
            lane_width_m=3.0,
            speed_limit_ms=12.5,
            vehicles_per_km_h=60.0,
            pedestrians_per_km_h=80.0,
            fleet=(("car", 0.78), ("suv", 0.08), ("van", 0.10), ("bus", 0.04)),
            speed_factor=1.15,
            speed_dev=0.15,
            accel_scale=1.3,
            tau_s=0.9,
            sigma=0.5,
            origin_m=(15500.0, 33500.0),
        ),
    )
}


def city(track: str) -> CityStyle:
    """The style of ``track``, raising with the list of known tracks when it is unknown."""
    try:
        return CITIES[track]
    except KeyError:
        raise BenchmarkError(f"unknown city {track!r}; known: {', '.join(CITIES)}") from None
