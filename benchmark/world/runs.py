"""One unit of generation work each: preparing a district, and simulating one (district, weather, seed) run.

Both are plain functions of picklable arguments so that worker processes (local, or a cluster's) can
run them. Each writes its result into a partial folder of its own (``<name>.partial-<host>-<pid>``)
under the staging folder and commits it with one atomic rename, so a killed generation leaves either a
complete result or a partial folder that is thrown away. A cluster may run one task twice at once (a
worker thought lost goes on running); both attempts write the same bytes, the first rename commits and
the second attempt discards its copy.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
import socket
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from benchmark.io import atomic_write_bytes, atomic_write_text
from benchmark.world.cities import city
from benchmark.world.citymap import CityMap, read_city_map
from benchmark.world.districts import District, RoundaboutGrid, draw_district
from benchmark.world.demand import write_demand
from benchmark.world.network import NET_FILE, build_network
from benchmark.world.presets import Preset
from benchmark.world.scenes import cut_run
from benchmark.world.simulate import load_recording, run_sumo
from benchmark.world.weather import weather

CITY_MAP_FILE = "city_map.pkl"
RUN_FILE = "run.json"
INDEX_FILE = "scenes.jsonl"
DISTRICT_FILE = "district.json"


def derive_seed(*parts: object) -> int:
    """A 31-bit seed from the global seed and names: stable across processes and Python versions."""
    digest = hashlib.sha256("/".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


@dataclass(frozen=True)
class RunSpec:
    """One simulation run.

    Attributes:
        split: ``train``, ``development`` or ``evaluation``.
        track: the city style (a Shifts track name, or a ladder variant).
        precipitation: weather (Shifts precipitation name).
        district: the district of the city the run simulates.
        index: run number within its (split, track, precipitation, district).
        seed: seed of the demand, the simulation and the cutting.
        record_s: recorded time, cut into windows.
    """

    split: str
    track: str
    precipitation: str
    district: int
    index: int
    seed: int
    record_s: float

    @property
    def key(self) -> str:
        """Unique, file-name-safe name of the run."""
        return f"{self.split}-{self.track}-d{self.district:02d}-{self.precipitation}-{self.index:02d}"

    @property
    def district_name(self) -> str:
        """Name of the run's district folder, ``<track>-<district>``."""
        return f"{self.track}-{self.district:02d}"


def _partial(final: Path) -> Path:
    """A fresh partial folder beside ``final``, private to this process."""
    partial = final.with_name(f"{final.name}.partial-{socket.gethostname()}-{os.getpid()}")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    return partial


def _commit(partial: Path, final: Path) -> None:
    """Rename ``partial`` to ``final``; when another attempt committed first, keep its (identical) copy."""
    try:
        partial.rename(final)
    except OSError:
        if not final.is_dir():
            raise
        shutil.rmtree(partial)


def district_of(track: str, index: int, seed: int) -> District:
    """District ``index`` of city ``track`` under the global ``seed``."""
    return draw_district(city(track), index, np.random.default_rng(derive_seed(seed, "district", track, index)))


def prepare_district(track: str, index: int, seed: int, staging: Path) -> str:
    """Build the network and map of a district into ``staging/cities/<track>-<index>``; returns its name.

    ``district.json`` beside the network records every drawn parameter.
    """
    d = district_of(track, index, seed)
    final = staging / "cities" / d.name
    if (final / CITY_MAP_FILE).exists():
        return d.name
    partial = _partial(final)
    net = build_network(d, city(track), derive_seed(seed, "net", d.name), partial)
    city_map = read_city_map(net, d.origin_m)
    atomic_write_bytes(partial / CITY_MAP_FILE, pickle.dumps(city_map, protocol=pickle.HIGHEST_PROTOCOL))
    atomic_write_text(partial / DISTRICT_FILE, json.dumps(asdict(d), indent=1) + "\n")
    _commit(partial, final)
    return d.name


def read_district(staging: Path, name: str) -> District:
    """The district committed under ``staging/cities/<name>``."""
    raw = json.loads((staging / "cities" / name / DISTRICT_FILE).read_text(encoding="utf-8"))
    ra = raw.pop("roundabouts")
    return District(**{**raw, "layout_args": tuple(raw["layout_args"]), "origin_m": tuple(raw["origin_m"]),
                       "roundabouts": RoundaboutGrid(**ra) if ra else None})


def execute_run(spec: RunSpec, preset: Preset, staging: Path) -> dict[str, object]:
    """Simulate one run and write its scenes into ``staging/runs/<key>``.

    The run's district must have been prepared (:func:`prepare_district`).

    Returns:
        The run summary also written to ``run.json``: counts, rejections per reason and timings.
    """
    final = staging / "runs" / spec.key
    if (final / RUN_FILE).exists():
        return json.loads((final / RUN_FILE).read_text(encoding="utf-8"))
    partial = _partial(final)
    (partial / "scenes").mkdir()
    work = partial / "sumo"
    work.mkdir()
    style, w = city(spec.track), weather(spec.precipitation)
    district = read_district(staging, spec.district_name)
    city_dir = staging / "cities" / spec.district_name
    city_map: CityMap = pickle.loads((city_dir / CITY_MAP_FILE).read_bytes())
    net = city_dir / NET_FILE
    end_s = preset.warmup_s + spec.record_s + 10.0  # the last window needs its full 10 s
    timings: dict[str, float] = {}
    t = time.perf_counter()
    write_demand(style, district, w, net, spec.seed, end_s, work)
    timings["demand_s"] = time.perf_counter() - t
    t = time.perf_counter()
    run_sumo(net, work, spec.seed, end_s, preset.warmup_s)
    rec = load_recording(work, preset.warmup_s, end_s)
    timings["simulate_s"] = time.perf_counter() - t
    t = time.perf_counter()
    rng = np.random.default_rng(spec.seed)
    scenes, rejected = cut_run(rec, city_map, district.origin_m, style.track, w, preset.cut, rng,
                               f"{spec.key}/{spec.seed}")
    lines = []
    for s in scenes:
        atomic_write_bytes(partial / "scenes" / f"{s.scene_id}.pb", s.data)
        lines.append(json.dumps({"id": s.scene_id, "tags": s.tags, "requests": s.n_requests,
                                 "tag_counts": list(s.tag_counts)}))
    timings["cut_s"] = time.perf_counter() - t
    atomic_write_text(partial / INDEX_FILE, "".join(line + "\n" for line in lines))
    shutil.rmtree(work)
    summary: dict[str, object] = {
        "key": spec.key, "split": spec.split, "track": spec.track, "precipitation": spec.precipitation,
        "district": spec.district_name, "family": district.family, "seed": spec.seed, "scenes": len(scenes),
        "requests": int(sum(s.n_requests for s in scenes)), "rejected": dict(sorted(rejected.items())),
        "timings": {k: round(v, 3) for k, v in timings.items()},
    }
    atomic_write_text(partial / RUN_FILE, json.dumps(summary, indent=1) + "\n")
    _commit(partial, final)
    return summary


def read_index(run_dir: Path) -> list[dict[str, object]]:
    """The scene entries a committed run recorded, in cutting order."""
    text = (run_dir / INDEX_FILE).read_text(encoding="utf-8")
    return [json.loads(line) for line in text.splitlines() if line]
