"""Traffic demand: vehicle types for a (city, weather) pair, vehicle trips and pedestrian walks.

Vehicles are drawn from a ``vTypeDistribution`` (cars, SUVs, vans, trucks, buses) whose driver
parameters combine the city's habits with the weather; every type uses IDM car following, which is
smooth at 0.2 s steps. Trips run from border to border (``--fringe-factor max``) so that vehicles do
not pop into existence in the middle of a scene. duarouter copies the drawn types into the route file,
so SUMO must not load the type file again.
"""

from __future__ import annotations

from pathlib import Path

from benchmark.io import atomic_write_text
from benchmark.world.cities import VEHICLE_CLASSES, CityStyle
from benchmark.world.districts import District
from benchmark.world.sumo_tools import run_checked, tool
from benchmark.world.weather import Weather

VTYPES_FILE = "vtypes.add.xml"
PED_TYPE_FILE = "ped.add.xml"
VEHICLE_ROUTES = "veh.rou.xml"
PEDESTRIAN_ROUTES = "ped.rou.xml"
DISTRIBUTION_ID = "fleet"
PEDESTRIAN_TYPE = "walker"
PEDESTRIAN_DIMS_M = (0.5, 0.6, 1.7)  # length, width, height of every pedestrian box
MIN_GAP_M = 2.0  # standstill gap; weather stretches the time headway instead


def driver_params(style: CityStyle, w: Weather) -> dict[str, float]:
    """Driver parameters shared by the fleet of ``style`` under ``w`` (before per-class engines).

    Returns:
        ``speed_factor``, ``speed_dev``, ``accel_scale``, ``tau_s`` and ``sigma``.
    """
    return {
        "speed_factor": style.speed_factor * w.speed_scale,
        # IDM ignores sigma, so weather imperfection also widens the spread of desired speeds
        "speed_dev": style.speed_dev + 0.5 * w.sigma_add,
        "accel_scale": style.accel_scale * w.accel_scale,
        "tau_s": style.tau_s * w.tau_scale,
        "sigma": min(1.0, style.sigma + w.sigma_add),
    }


def vtypes_xml(style: CityStyle, w: Weather) -> str:
    """The ``vTypeDistribution`` of ``style`` under weather ``w`` as an additional-file string."""
    p = driver_params(style, w)
    lo, hi = 0.5 * p["speed_factor"], 1.5 * p["speed_factor"]
    lines = ["<additional>", f'    <vTypeDistribution id="{DISTRIBUTION_ID}">']
    for name, prob in style.fleet:
        v = VEHICLE_CLASSES[name]
        lines.append(
            f'        <vType id="{v.name}" probability="{prob}" vClass="{v.vclass}" carFollowModel="IDM" '
            f'length="{v.length_m}" width="{v.width_m}" height="{v.height_m}" minGap="{MIN_GAP_M}" '
            f'accel="{v.accel_ms2 * p["accel_scale"]:.3f}" decel="{v.decel_ms2 * p["accel_scale"]:.3f}" '
            f'emergencyDecel="9.0" tau="{p["tau_s"]:.3f}" sigma="{p["sigma"]:.3f}" '
            f'speedFactor="normc({p["speed_factor"]:.3f},{p["speed_dev"]:.3f},{lo:.3f},{hi:.3f})"/>'
        )
    lines += ["    </vTypeDistribution>", "</additional>", ""]
    return "\n".join(lines)


def write_demand(style: CityStyle, district: District, w: Weather, net: Path, seed: int, end_s: float,
                 work: Path) -> tuple[Path, Path]:
    """Write vehicle and pedestrian route files for one simulation run into ``work``.

    Args:
        style: the city (fleet, drivers, pedestrians).
        district: the district (traffic density).
        w: the weather of the run.
        net: the city's network file.
        seed: seeds both trip generators.
        end_s: last departure time (the run's end).
        work: the run's working folder.

    Returns:
        The vehicle route file, and an additional file of the pedestrian type; the pedestrian routes
        are at ``work / PEDESTRIAN_ROUTES``.
    """
    atomic_write_text(work / VTYPES_FILE, vtypes_xml(style, w))
    length, width, height = PEDESTRIAN_DIMS_M
    atomic_write_text(
        work / PED_TYPE_FILE,
        f'<additional>\n    <vType id="{PEDESTRIAN_TYPE}" vClass="pedestrian" length="{length}" '
        f'width="{width}" height="{height}"/>\n</additional>\n',
    )
    common = ["-n", str(net), "--seed", str(seed), "-b", "0", "-e", f"{end_s:g}"]
    run_checked(
        [
            tool("randomTrips.py"), *common, "-a", VTYPES_FILE, "-o", "veh.trips.xml", "-r", VEHICLE_ROUTES,
            "--prefix", "veh", "--insertion-density", f"{district.vehicles_per_km_h:g}", "--fringe-factor", "max",
            "--min-distance", "250", "--random-routing-factor", "2.0", "--validate", "--remove-loops",
            "--vclass", "passenger",
            "--trip-attributes", f'type="{DISTRIBUTION_ID}" departLane="best" departSpeed="max"',
        ],
        work,
        f"vehicle demand for {style.track}",
    )
    run_checked(
        [
            tool("randomTrips.py"), *common, "-a", PED_TYPE_FILE, "-o", "ped.trips.xml", "-r", PEDESTRIAN_ROUTES,
            "--pedestrians", "--prefix", "ped", "--insertion-density", f"{style.pedestrians_per_km_h:g}",
            "--max-distance", "600", "--trip-attributes", f'type="{PEDESTRIAN_TYPE}"',
        ],
        work,
        f"pedestrian demand for {style.track}",
    )
    return work / VEHICLE_ROUTES, work / PED_TYPE_FILE
