"""Weather and light: how precipitation changes driving and sensing, and the per-scene condition tags.

Precipitation is fixed per simulation run because it changes the drivers (vehicle types are written
once per run): slower desired speeds, gentler accelerations, longer headways, more imperfection. It
also degrades the recorded tracks: position, velocity and yaw noise and dropped detections, which
night makes worse. Day time, season and sun phase are drawn per scene, consistent with the weather
(snow falls in winter) and with each other (afternoons are in daylight).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.errors import BenchmarkError


@dataclass(frozen=True)
class Weather:
    """Behaviour and sensing under one precipitation tag.

    Attributes:
        precipitation: the Shifts ``Precipitation`` enum name.
        speed_scale: multiplies the drivers' desired speed factor.
        accel_scale: multiplies acceleration and comfortable deceleration.
        tau_scale: multiplies the desired time headway.
        sigma_add: added to the driver imperfection (capped at 1).
        position_noise_m: std of the recorded position error per axis.
        velocity_noise_ms: std of the recorded velocity error per axis.
        yaw_noise_rad: std of the recorded yaw error.
        dropout: probability that a track is missing at a step.
        seasons: seasons this weather is drawn in, with their probabilities.
    """

    precipitation: str
    speed_scale: float
    accel_scale: float
    tau_scale: float
    sigma_add: float
    position_noise_m: float
    velocity_noise_ms: float
    yaw_noise_rad: float
    dropout: float
    seasons: tuple[tuple[str, float], ...]


WEATHERS: dict[str, Weather] = {
    w.precipitation: w
    for w in (
        Weather("kNoPrecipitation", 1.0, 1.0, 1.0, 0.0, 0.05, 0.10, 0.01, 0.002,
                (("kWinter", 0.15), ("kSpring", 0.25), ("kSummer", 0.35), ("kAutumn", 0.25))),
        Weather("kRain", 0.92, 0.85, 1.30, 0.15, 0.20, 0.50, 0.04, 0.008,
                (("kSpring", 0.35), ("kSummer", 0.25), ("kAutumn", 0.40))),
        # sleet is a valid tag; the canonical partition excludes it, so no preset generates it
        Weather("kSleet", 0.88, 0.75, 1.45, 0.20, 0.25, 0.65, 0.05, 0.012,
                (("kWinter", 0.40), ("kSpring", 0.25), ("kAutumn", 0.35))),
        Weather("kSnow", 0.85, 0.70, 1.60, 0.25, 0.30, 0.80, 0.06, 0.015,
                (("kWinter", 0.85), ("kSpring", 0.05), ("kAutumn", 0.10))),
    )
}

DAY_TIMES = (("kNight", 0.15), ("kMorning", 0.30), ("kAfternoon", 0.35), ("kEvening", 0.20))
# sun phase given day time: nights are dark or twilight, evenings and mornings can be either
SUN_PHASES = {
    "kNight": (("kAstronomicalNight", 0.8), ("kTwilight", 0.2)),
    "kMorning": (("kTwilight", 0.3), ("kDaylight", 0.7)),
    "kAfternoon": (("kDaylight", 1.0),),
    "kEvening": (("kTwilight", 0.5), ("kDaylight", 0.3), ("kAstronomicalNight", 0.2)),
}
NIGHT_NOISE_SCALE = 1.6  # tracking noise multiplier in the dark
NIGHT_DROPOUT_ADD = 0.005


def weather(precipitation: str) -> Weather:
    """The weather of a ``Precipitation`` enum name, raising with the known names otherwise."""
    try:
        return WEATHERS[precipitation]
    except KeyError:
        raise BenchmarkError(f"unknown precipitation {precipitation!r}; known: {', '.join(WEATHERS)}") from None


def draw_name(rng: np.random.Generator, table: tuple[tuple[str, float], ...]) -> str:
    """One name of a ``(name, probability)`` table, drawn with ``rng`` (probabilities normalised)."""
    names = [n for n, _ in table]
    probs = np.array([p for _, p in table], dtype=float)
    return names[int(rng.choice(len(names), p=probs / probs.sum()))]


@dataclass(frozen=True)
class Conditions:
    """Scene tags of one scene and the sensing noise that goes with them.

    Attributes:
        day_time, season, sun_phase, precipitation: Shifts enum names.
        position_noise_m, velocity_noise_ms, yaw_noise_rad, dropout: as in :class:`Weather`, after night.
    """

    day_time: str
    season: str
    sun_phase: str
    precipitation: str
    position_noise_m: float
    velocity_noise_ms: float
    yaw_noise_rad: float
    dropout: float


def draw_conditions(w: Weather, rng: np.random.Generator) -> Conditions:
    """Draw day time, season and sun phase for one scene under weather ``w``.

    Darkness (astronomical night, or night-time twilight) scales the tracking noise by
    ``NIGHT_NOISE_SCALE`` and adds ``NIGHT_DROPOUT_ADD`` to the dropout rate.
    """
    day_time = draw_name(rng, DAY_TIMES)
    sun_phase = draw_name(rng, SUN_PHASES[day_time])
    season = draw_name(rng, w.seasons)
    dark = sun_phase == "kAstronomicalNight" or day_time == "kNight"
    scale = NIGHT_NOISE_SCALE if dark else 1.0
    return Conditions(
        day_time=day_time,
        season=season,
        sun_phase=sun_phase,
        precipitation=w.precipitation,
        position_noise_m=w.position_noise_m * scale,
        velocity_noise_ms=w.velocity_noise_ms * scale,
        yaw_noise_rad=w.yaw_noise_rad * scale,
        dropout=w.dropout + (NIGHT_DROPOUT_ADD if dark else 0.0),
    )
