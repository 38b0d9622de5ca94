"""Cutting 10-second Shifts scenes out of a recorded simulation run.

Every ``stride_s`` a window of 50 steps (25 past, 25 future at 5 Hz) is considered. Egos are vehicles
present at all 50 steps that move at least 10 m, preferring those that pass through a junction
(turns and yields are where multimodality lives), at least ``ego_spacing_m`` apart at the prediction
time. A scene keeps the vehicles and pedestrians that come within ``agent_radius_m`` of the ego, the
map around it and the traffic-light states of the past steps.

Requests are vehicles within the radius, present at the prediction time (past index 24) and at all
25 future steps after sensing dropouts. SUMO queues stand still far more often than real traffic, so a
stationary request is kept with probability ``keep_stationary`` only. Degenerate windows are rejected
and counted per reason: ``no_ego`` (no vehicle qualifies), ``teleport`` or ``collision`` (a track in
the scene jumps or collides), ``gridlock`` (almost every vehicle stands still for 10 s),
``stationary`` (no request moves 2 m) and ``no_requests``.
"""

from __future__ import annotations

import hashlib
from collections import Counter
from dataclasses import dataclass

import numpy as np

from benchmark.data.trajectory_tags import tag_lists, trajectory_tags
from benchmark.formats import shifts_pb2 as pb
from benchmark.world.cities import VEHICLE_CLASSES
from benchmark.world.citymap import CityMap, light_state, path_graph
from benchmark.world.convert import front_to_centre, heading_vectors, sumo_angle_to_yaw, to_agent_frame
from benchmark.world.demand import PEDESTRIAN_DIMS_M
from benchmark.world.simulate import Recording, Tracks
from benchmark.world.weather import Conditions, Weather, draw_conditions

PAST, FUTURE = 25, 25
WINDOW = PAST + FUTURE
T0 = PAST - 1  # index of the prediction time
PEDESTRIAN_ID_BASE = 1_000_000  # pedestrian track ids live apart from vehicle ids (ego is 0)


@dataclass(frozen=True)
class CutConfig:
    """How scenes are cut from a run.

    Attributes:
        stride_s: time between consecutive windows.
        max_egos_per_window: scenes per window at most.
        ego_spacing_m: minimum distance between the egos of one window.
        ego_min_move_m: an ego moves at least this far in the 10 s.
        agent_radius_m: vehicles and pedestrians closer to the ego than this at some past step are kept.
        map_half_size_m: half side of the square map crop around the ego.
        keep_stationary: probability of keeping a stationary request.
        gridlock_share: reject when at least this share of the scene's vehicles stand still all 10 s.
    """

    stride_s: float = 10.0
    max_egos_per_window: int = 16
    ego_spacing_m: float = 120.0
    ego_min_move_m: float = 10.0
    agent_radius_m: float = 60.0
    map_half_size_m: float = 130.0
    keep_stationary: float = 0.3
    gridlock_share: float = 0.9


@dataclass(frozen=True)
class CutScene:
    """One scene ready to be written: id, serialized bytes, scene tags and request tag counts."""

    scene_id: str
    data: bytes
    tags: dict[str, str]
    n_requests: int
    tag_counts: tuple[int, ...]


def _window(t: Tracks, s0: int) -> dict[str, np.ndarray]:
    """Dense (n, 50) arrays of the actors seen in steps s0 .. s0 + 49 (NaN where absent)."""
    lo, hi = t.offsets[s0], t.offsets[s0 + WINDOW]
    ident = t.ident[lo:hi]
    codes, row = np.unique(ident, return_inverse=True)
    col = t.step[lo:hi] - s0
    n = len(codes)
    out: dict[str, np.ndarray] = {"codes": codes}
    for name in ("x", "y", "angle", "speed", "accel"):
        a = np.full((n, WINDOW), np.nan)
        a[row, col] = getattr(t, name)[lo:hi]
        out[name] = a
    internal = np.zeros((n, WINDOW), dtype=bool)
    internal[row, col] = t.internal[lo:hi]
    out["internal"] = internal
    kind = np.zeros(n, dtype=np.int64)
    kind[row] = t.kind[lo:hi]
    out["kind"] = kind
    return out


def _vehicle_states(w: dict[str, np.ndarray], kinds: list[str]) -> dict[str, np.ndarray]:
    """True Shifts states (centre, yaw, velocity, acceleration, dims) of the window's vehicles."""
    dims = np.array([[VEHICLE_CLASSES[k].length_m, VEHICLE_CLASSES[k].width_m, VEHICLE_CLASSES[k].height_m]
                     for k in kinds]).reshape(-1, 3)[w["kind"]]
    yaw = sumo_angle_to_yaw(w["angle"])
    cx, cy = front_to_centre(w["x"], w["y"], yaw, dims[:, :1])
    vx, vy = heading_vectors(w["speed"], yaw)
    ax, ay = heading_vectors(w["accel"], yaw)
    return {"x": cx, "y": cy, "yaw": yaw, "vx": vx, "vy": vy, "ax": ax, "ay": ay, "dims": dims}


def _fill_vehicle(track: pb.VehicleTrack, tid: int, s: dict[str, np.ndarray], i: int, j: int) -> None:
    track.track_id = tid
    p, d, v, a = track.position, track.dimensions, track.linear_velocity, track.linear_acceleration
    p.x, p.y = s["x"][i, j], s["y"][i, j]
    d.x, d.y, d.z = s["dims"][i]
    v.x, v.y = s["vx"][i, j], s["vy"][i, j]
    a.x, a.y = s["ax"][i, j], s["ay"][i, j]
    track.yaw = s["yaw"][i, j]


def _noisy(s: dict[str, np.ndarray], rows: np.ndarray, cond: Conditions, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Recorded copies of the states of ``rows``: tracking noise on position, velocity and yaw."""
    n = len(rows)
    out = {k: v[rows].copy() for k, v in s.items()}
    for key, sd in (("x", cond.position_noise_m), ("y", cond.position_noise_m), ("vx", cond.velocity_noise_ms),
                    ("vy", cond.velocity_noise_ms), ("ax", cond.velocity_noise_ms), ("ay", cond.velocity_noise_ms),
                    ("yaw", cond.yaw_noise_rad)):
        out[key] = out[key] + rng.normal(0.0, sd, size=(n, WINDOW))
    return out


def cut_run(
    rec: Recording,
    city_map: CityMap,
    origin_m: tuple[float, float],
    track: str,
    w: Weather,
    cfg: CutConfig,
    rng: np.random.Generator,
    run_key: str,
) -> tuple[list[CutScene], Counter[str]]:
    """Cut all scenes of one run.

    Args:
        rec: the run's recording (SUMO coordinates).
        city_map: the district's map (world coordinates = SUMO + ``origin_m``).
        origin_m: the district's map offset.
        track: the city (Shifts track name) written into the scene tags.
        w: the run's weather.
        cfg: cutting parameters.
        rng: the run's generator; the same generator state gives the same scenes.
        run_key: unique name of the run, part of every scene id.

    Returns:
        The scenes in cutting order, and the number of rejected windows or egos per reason.
    """
    rejected: Counter[str] = Counter()
    scenes: list[CutScene] = []
    stride = max(1, int(round(cfg.stride_s / 0.2)))
    origin = np.asarray(origin_m, dtype=np.float64)
    bad_step = rec.bad_events[:, 1] if len(rec.bad_events) else np.zeros(0, dtype=np.int64)
    for s0 in range(int(rng.integers(0, stride)), rec.n_steps - WINDOW + 1, stride):
        win = _window(rec.vehicles, s0)
        if len(win["codes"]) == 0:
            rejected["no_ego"] += 1
            continue
        in_win = (bad_step >= s0) & (bad_step < s0 + WINDOW)
        bad = {int(c): str(k) for (c, _), k in zip(rec.bad_events[in_win], rec.bad_kinds[in_win])}
        is_bad = np.array([int(c) in bad for c in win["codes"]])
        egos = _pick_egos(win, is_bad, cfg, rng)
        if not egos:
            rejected["no_ego"] += 1
            continue
        states = _vehicle_states(win, rec.vehicles.kinds)
        states["x"] = states["x"] + origin[0]
        states["y"] = states["y"] + origin[1]
        peds = None
        for e in egos:
            if peds is None:
                peds = _window(rec.pedestrians, s0)
            result = _scene(win, states, peds, e, is_bad, bad, rec, city_map, origin, track, w, cfg, rng, run_key, s0)
            if isinstance(result, str):
                rejected[result] += 1
            else:
                scenes.append(result)
    return scenes, rejected


def _pick_egos(win: dict[str, np.ndarray], is_bad: np.ndarray, cfg: CutConfig, rng: np.random.Generator) -> list[int]:
    """Rows of the window's egos: present at all 50 steps, moving ``ego_min_move_m``, without a jump or
    collision, in random order with those through a junction first, ``ego_spacing_m`` apart at the
    prediction time, at most ``max_egos_per_window``. Empty when no vehicle qualifies."""
    x, y = win["x"], win["y"]
    full = (~np.isnan(x)).all(axis=1)
    moved = np.hypot(x[:, -1] - x[:, 0], y[:, -1] - y[:, 0])
    cand = np.nonzero(full & (np.nan_to_num(moved) >= cfg.ego_min_move_m) & ~is_bad)[0]
    if len(cand) == 0:
        return []
    cand = cand[rng.permutation(len(cand))]
    cand = cand[np.argsort(~win["internal"][cand].any(axis=1), kind="stable")]
    egos: list[int] = []
    for e in cand:
        if all(np.hypot(x[e, T0] - x[o, T0], y[e, T0] - y[o, T0]) >= cfg.ego_spacing_m for o in egos):
            egos.append(int(e))
            if len(egos) == cfg.max_egos_per_window:
                break
    return egos


def _scene(
    win: dict[str, np.ndarray],
    states: dict[str, np.ndarray],
    peds: dict[str, np.ndarray],
    e: int,
    is_bad: np.ndarray,
    bad: dict[int, str],
    rec: Recording,
    city_map: CityMap,
    origin: np.ndarray,
    track: str,
    w: Weather,
    cfg: CutConfig,
    rng: np.random.Generator,
    run_key: str,
    s0: int,
) -> CutScene | str:
    """The scene of ego row ``e`` of the window starting at step ``s0``, or the reason it is rejected.

    ``win`` and ``states`` are the window's vehicles (SUMO rows and true Shifts states in world
    coordinates), ``peds`` its pedestrians, ``is_bad``/``bad`` the vehicles with a jump or collision.
    """
    x, y = states["x"], states["y"]
    dist = np.hypot(x - x[e], y - y[e])
    agents = _agents(dist, states, win["codes"], e, is_bad, bad, cfg)
    if isinstance(agents, str):
        return agents
    cond = draw_conditions(w, rng)
    obs = _noisy(states, agents, cond, rng)
    seen = ~np.isnan(x[agents]) & (rng.random(x[agents].shape) >= cond.dropout)
    req, tags, frame = _requests(states, agents, seen, dist[agents, T0], cfg, rng)
    if len(req) == 0:
        return "no_requests"
    if np.linalg.norm(frame[:, PAST:], axis=2).max() < 2.0:
        return "stationary"

    scene = pb.Scene()
    scene.id = hashlib.sha1(f"{run_key}/{s0}/{int(win['codes'][e])}".encode()).hexdigest()
    track_ids = win["codes"][agents].astype(np.int64) + 1
    for j in range(WINDOW):
        frame_tracks = (scene.past_vehicle_tracks if j < PAST else scene.future_vehicle_tracks).add()
        for i in np.nonzero(seen[:, j])[0]:
            _fill_vehicle(frame_tracks.tracks.add(), int(track_ids[i]), obs, int(i), j)
        _fill_vehicle((scene.past_ego_track if j < PAST else scene.future_ego_track).add(), 0, states, e, j)
    _add_pedestrians(scene, peds, (x[e], y[e]), origin, cond, cfg, rng)
    for i, row in zip(req, tag_lists(tags)):
        r = scene.prediction_requests.add()
        r.track_id = int(track_ids[i])
        r.trajectory_tags.extend(row)
    graph, used = path_graph(city_map, np.array([x[e, T0], y[e, T0]]), cfg.map_half_size_m)
    scene.path_graph.CopyFrom(graph)
    _add_lights(scene, rec, city_map, used, s0)
    tags_dict = _set_scene_tags(scene.scene_tags, cond, track)
    return CutScene(scene.id, scene.SerializeToString(), tags_dict, len(req), tuple(int(c) for c in tags.sum(axis=0)))


def _agents(dist: np.ndarray, states: dict[str, np.ndarray], codes: np.ndarray, e: int, is_bad: np.ndarray,
            bad: dict[int, str], cfg: CutConfig) -> np.ndarray | str:
    """Rows of the vehicles the ego saw within the radius at some past step (``dist``: (V, 50) to the ego),
    or the reason the scene is rejected: one of them jumped or collided, or almost all stand still."""
    # the ego's sensors saw them in the past: vehicles that only show up in the future are left out
    near = np.where(np.isnan(dist[:, :PAST]), np.inf, dist[:, :PAST]).min(axis=1) <= cfg.agent_radius_m
    near[e] = False
    agents = np.nonzero(near)[0]
    if is_bad[agents].any():
        return "collision" if any(bad[int(codes[a])] == "collision" for a in agents[is_bad[agents]]) else "teleport"
    px, py = states["x"][agents], states["y"][agents]
    spread = np.hypot(px - np.nanmean(px, axis=1, keepdims=True), py - np.nanmean(py, axis=1, keepdims=True))
    still = np.where(np.isnan(spread), 0.0, spread).max(axis=1) < 0.5
    if len(agents) >= 3 and still.mean() >= cfg.gridlock_share:
        return "gridlock"
    return agents


def _requests(states: dict[str, np.ndarray], agents: np.ndarray, seen: np.ndarray, dist_now: np.ndarray,
              cfg: CutConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The agents (indices into ``agents``) that become requests, their trajectory tags and their true
    (50, 2) tracks in their own frame; stationary ones are kept with probability ``keep_stationary``."""
    valid = seen[:, T0] & seen[:, PAST:].all(axis=1) & (dist_now <= cfg.agent_radius_m)
    req = np.nonzero(valid)[0]
    # tags describe what the vehicle really did: true positions in its true frame
    true_pts = np.stack([states["x"][agents][req], states["y"][agents][req]], axis=-1)
    frame = to_agent_frame(true_pts, true_pts[:, T0], states["yaw"][agents[req], T0])
    tags = trajectory_tags(frame[:, PAST:], frame[:, :PAST])
    keep = ~tags[:, pb.kStationary] | (rng.random(len(req)) < cfg.keep_stationary)
    return req[keep], tags[keep], frame[keep]


def _add_lights(scene: pb.Scene, rec: Recording, city_map: CityMap, used: list[int], s0: int) -> None:
    """The states of the map's ``used`` light sections at the 25 past steps of the window from ``s0``."""
    states_of = {tls: rec.tls_states_between(tls, s0, s0 + PAST) for tls in {city_map.sections[i - 1][0] for i in used}}
    for j in range(PAST):
        lights = scene.traffic_lights.add()
        for sid in used:
            tls, link = city_map.sections[sid - 1]
            state = states_of[tls][j]
            sec = lights.sections.add()
            sec.id = sid
            sec.state = light_state(state[link]) if state is not None and link < len(state) else pb.STATE_UNKNOWN


def _set_scene_tags(st: pb.SceneTags, cond: Conditions, track: str) -> dict[str, str]:
    """Writes the scene's tags; returns them by name."""
    st.day_time, st.season, st.track = pb.DayTimeTag.Value(cond.day_time), pb.SeasonTag.Value(cond.season), pb.Track.Value(track)
    st.sun_phase, st.precipitation = pb.SunPhaseTag.Value(cond.sun_phase), pb.Precipitation.Value(cond.precipitation)
    return {"day_time": cond.day_time, "season": cond.season, "track": track,
            "sun_phase": cond.sun_phase, "precipitation": cond.precipitation}


def _add_pedestrians(
    scene: pb.Scene,
    peds: dict[str, np.ndarray],
    ego_xy: tuple[np.ndarray, np.ndarray],
    origin: np.ndarray,
    cond: Conditions,
    cfg: CutConfig,
    rng: np.random.Generator,
) -> None:
    """Add the pedestrians within the radius of the ego's (50,) track ``ego_xy``, with sensing noise."""
    if len(peds["codes"]) == 0:
        for j in range(WINDOW):
            (scene.past_pedestrian_tracks if j < PAST else scene.future_pedestrian_tracks).add()
        return
    x = peds["x"] + origin[0]
    y = peds["y"] + origin[1]
    d = np.hypot(x - ego_xy[0][None, :], y - ego_xy[1][None, :])
    near = np.nonzero(np.nanmin(np.where(np.isnan(d), np.inf, d), axis=1) <= cfg.agent_radius_m)[0]
    yaw = sumo_angle_to_yaw(peds["angle"][near])
    vx, vy = heading_vectors(peds["speed"][near], yaw)
    shape = (len(near), WINDOW)
    x = x[near] + rng.normal(0.0, cond.position_noise_m, shape)
    y = y[near] + rng.normal(0.0, cond.position_noise_m, shape)
    vx = vx + rng.normal(0.0, cond.velocity_noise_ms, shape)
    vy = vy + rng.normal(0.0, cond.velocity_noise_ms, shape)
    seen = ~np.isnan(x) & (rng.random(shape) >= cond.dropout)
    ids = peds["codes"][near].astype(np.int64) + PEDESTRIAN_ID_BASE
    for j in range(WINDOW):
        frame = (scene.past_pedestrian_tracks if j < PAST else scene.future_pedestrian_tracks).add()
        for i in np.nonzero(seen[:, j])[0]:
            t = frame.tracks.add()
            t.track_id = int(ids[i])
            t.position.x, t.position.y = x[i, j], y[i, j]
            t.dimensions.x, t.dimensions.y, t.dimensions.z = PEDESTRIAN_DIMS_M
            t.linear_velocity.x, t.linear_velocity.y = vx[i, j], vy[i, j]
