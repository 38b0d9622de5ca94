"""Running one SUMO simulation at 5 Hz and loading what it recorded into flat arrays.

The ``sumo`` binary writes vehicle and person FCD as parquet (about twice as fast as a Python loop
over libsumo subscriptions), traffic-light switches through a ``SaveTLSSwitchStates`` event, and
collisions. :class:`Recording` holds the rows sorted by step with per-step offsets, so that a 10 s
window is a slice; vehicle ids, types and lanes are integer codes.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.io import atomic_write_text
from benchmark.world.demand import PEDESTRIAN_ROUTES, VEHICLE_ROUTES
from benchmark.world.sumo_tools import binary, run_checked

STEP_S = 0.2
TLS_FILE = "tls.xml"
JUMP_SLACK_M = 1.5  # position change a step may exceed speed * dt by before it counts as a jump


@dataclass
class Tracks:
    """Rows of one kind of actor, sorted by (step, id).

    Attributes:
        step: (R,) int32 step index (time / 0.2 s).
        ident: (R,) int32 actor code; ``names[ident]`` is the SUMO id.
        x, y: (R,) float64 SUMO position (vehicles: middle of the front bumper), metres.
        angle: (R,) float64 degrees clockwise from north.
        speed: (R,) float64 m/s.
        accel: (R,) float64 m/s^2 along the heading (zeros for pedestrians).
        kind: (R,) int32 code of the vType; ``kinds[kind]`` is its id.
        internal: (R,) bool, True on a junction-internal lane.
        offsets: (n_steps + 1,) rows of step s are ``offsets[s]:offsets[s + 1]``.
        names, kinds: code tables.
    """

    step: np.ndarray
    ident: np.ndarray
    x: np.ndarray
    y: np.ndarray
    angle: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    kind: np.ndarray
    internal: np.ndarray
    offsets: np.ndarray
    names: list[str]
    kinds: list[str]


@dataclass
class Recording:
    """Everything one run recorded.

    Attributes:
        vehicles, pedestrians: the actors.
        n_steps: number of recorded steps.
        tls_states: tls id -> (switch steps (S,) int, states list of S strings); char i is link i.
        bad_events: (E, 2) int array of (vehicle code, step) where a track jumped (teleport, gap) or
            collided; windows containing one are rejected.
        bad_kinds: (E,) str array, ``"teleport"`` or ``"collision"``.
    """

    vehicles: Tracks
    pedestrians: Tracks
    n_steps: int
    tls_states: dict[str, tuple[np.ndarray, list[str]]]
    bad_events: np.ndarray
    bad_kinds: np.ndarray

    def tls_states_between(self, tls_id: str, start: int, stop: int) -> list[str | None]:
        """States of ``tls_id`` in force at each step of ``start .. stop - 1``."""
        entry = self.tls_states.get(tls_id)
        if entry is None:
            return [None] * (stop - start)
        steps, states = entry
        idx = np.searchsorted(steps, np.arange(start, stop), side="right") - 1
        return [states[i] if i >= 0 else None for i in idx]


def run_sumo(net: Path, work: Path, seed: int, end_s: float, record_from_s: float) -> None:
    """Simulate ``net`` with the demand in ``work`` from 0 to ``end_s`` at 0.2 s steps.

    Args:
        net: network file.
        work: run folder holding the route files of :func:`benchmark.world.demand.write_demand`.
        seed: SUMO's random seed (driver imperfection, departures).
        end_s: simulation end.
        record_from_s: FCD is written from this time on (after the warm-up).
    """
    atomic_write_text(
        work / "tls.add.xml", f'<additional>\n    <timedEvent type="SaveTLSSwitchStates" dest="{TLS_FILE}"/>\n</additional>\n'
    )
    run_checked(
        [
            binary("sumo"), "-n", str(net), "-r", f"{VEHICLE_ROUTES},{PEDESTRIAN_ROUTES}",
            "-a", "tls.add.xml", "--step-length", f"{STEP_S}", "--seed", str(seed),
            "-e", f"{end_s:g}", "--lanechange.duration", "3", "--default.carfollowmodel", "IDM",
            "--time-to-teleport", "120", "--collision.action", "warn", "--collision-output", "collisions.xml",
            "--fcd-output", "fcd.parquet", "--person-fcd-output", "pfcd.parquet", "--fcd-output.acceleration",
            "--fcd-output.attributes", "x,y,angle,type,speed,lane,acceleration",
            "--device.fcd.begin", f"{record_from_s:g}", "--no-step-log", "--no-warnings",
        ],
        work,
        "sumo",
    )


def _tracks(frame: pd.DataFrame, prefix: str, has_accel: bool, first_step: int, n_steps: int) -> Tracks:
    step = np.rint(frame["timestep_time"].to_numpy() / STEP_S).astype(np.int64) - first_step
    keep = (step >= 0) & (step < n_steps)
    frame, step = frame[keep], step[keep]
    ident, names = pd.factorize(frame[f"{prefix}_id"], sort=True)
    kind, kinds = pd.factorize(frame[f"{prefix}_type"], sort=True)
    lanes = frame[f"{prefix}_lane"].astype("string").fillna("")
    internal = lanes.str.startswith(":").to_numpy(dtype=bool)
    order = np.lexsort((ident, step))
    step = step[order].astype(np.int32)
    offsets = np.searchsorted(step, np.arange(n_steps + 1)).astype(np.int64)
    accel = frame[f"{prefix}_acceleration"].to_numpy(np.float64) if has_accel else np.zeros(len(frame))
    return Tracks(
        step=step,
        ident=ident[order].astype(np.int32),
        x=frame[f"{prefix}_x"].to_numpy(np.float64)[order],
        y=frame[f"{prefix}_y"].to_numpy(np.float64)[order],
        angle=frame[f"{prefix}_angle"].to_numpy(np.float64)[order],
        speed=frame[f"{prefix}_speed"].to_numpy(np.float64)[order],
        accel=accel[order],
        kind=kind[order].astype(np.int32),
        internal=internal[order],
        offsets=offsets,
        names=[str(n) for n in names],
        kinds=[str(k) for k in kinds],
    )


def _jumps(t: Tracks) -> np.ndarray:
    """(E, 2) (vehicle code, step) where a track moved further than its speed allows or had a gap."""
    order = np.lexsort((t.step, t.ident))
    ident, step = t.ident[order], t.step[order]
    same = ident[1:] == ident[:-1]
    dt = (step[1:] - step[:-1]) * STEP_S
    dist = np.hypot(np.diff(t.x[order]), np.diff(t.y[order]))
    vmax = np.maximum(t.speed[order][1:], t.speed[order][:-1])
    bad = same & ((dist > vmax * dt + JUMP_SLACK_M) | (step[1:] - step[:-1] > 1))
    idx = np.nonzero(bad)[0]
    # flag both sides of the jump
    events = np.concatenate([np.stack([ident[idx], step[idx]], 1), np.stack([ident[idx + 1], step[idx + 1]], 1)])
    return events.astype(np.int64).reshape(-1, 2)


def load_recording(work: Path, record_from_s: float, end_s: float) -> Recording:
    """Read the outputs of :func:`run_sumo` in ``work``; steps count from ``record_from_s``."""
    first = int(round(record_from_s / STEP_S))
    n_steps = int(round(end_s / STEP_S)) - first
    vehicles = _tracks(pd.read_parquet(work / "fcd.parquet"), "vehicle", True, first, n_steps)
    pfile = work / "pfcd.parquet"
    peds = pd.read_parquet(pfile) if pfile.stat().st_size > 100 else None
    if peds is None or len(peds) == 0:
        peds = pd.DataFrame({c: pd.Series(dtype=t) for c, t in (
            ("timestep_time", float), ("person_id", str), ("person_x", float), ("person_y", float),
            ("person_angle", float), ("person_type", str), ("person_speed", float), ("person_lane", str))})
    pedestrians = _tracks(peds, "person", False, first, n_steps)
    tls: dict[str, tuple[list[int], list[str]]] = {}
    # SUMO writes no switch file for a city without traffic lights
    tls_events = ET.iterparse(work / TLS_FILE) if (work / TLS_FILE).exists() else ()
    for _, el in tls_events:
        if el.tag == "tlsState":
            s = int(round(float(el.get("time", "0")) / STEP_S)) - first
            steps, states = tls.setdefault(el.get("id", ""), ([], []))
            steps.append(s)
            states.append(el.get("state", ""))
        el.clear()
    tls_states = {k: (np.asarray(v[0], dtype=np.int64), v[1]) for k, v in tls.items()}
    events = [_jumps(vehicles)]
    kinds = [np.full(len(events[0]), "teleport")]
    code = {name: i for i, name in enumerate(vehicles.names)}
    coll = []
    for _, el in ET.iterparse(work / "collisions.xml"):
        if el.tag == "collision":
            s = int(round(float(el.get("time", "0")) / STEP_S)) - first
            for who in (el.get("collider"), el.get("victim")):
                if who in code:
                    coll.append((code[who], s))
        el.clear()
    events.append(np.asarray(coll, dtype=np.int64).reshape(-1, 2))
    kinds.append(np.full(len(coll), "collision"))
    return Recording(
        vehicles=vehicles,
        pedestrians=pedestrians,
        n_steps=n_steps,
        tls_states=tls_states,
        bad_events=np.concatenate(events),
        bad_kinds=np.concatenate(kinds),
    )
