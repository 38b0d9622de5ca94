"""Assembling a generation's output: the split folders from the committed runs, and the manifest.

Scenes are written in sorted scene-id order from the runs committed under the staging folder, so an
interrupted and resumed generation gives the same bytes as an uninterrupted one. Scene files are
hard links into the staging folder where the file system allows (a copy otherwise).
"""

from __future__ import annotations

import json
import os
import platform
import shutil
from collections import Counter
from dataclasses import asdict
from pathlib import Path

from benchmark.io import atomic_write_text
from benchmark.provenance import provenance
from benchmark.world.ladder import EVALUATION_FOLDER, LADDER_DIR, LADDER_FILE, LEVELS, ladder_document
from benchmark.world.presets import DATA_VERSION, SPLITS, Preset
from benchmark.world.runs import RunSpec, read_index
from benchmark.world.sumo_tools import sumo_version


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def assemble_folder(staging: Path, specs: list[RunSpec], pb_dir: Path, tags_file: Path,
                     shard_size: int) -> dict[str, object]:
    """Write one scene folder and its tags file from the committed runs ``specs``; returns its counts."""
    entries = []
    for spec in specs:
        run_dir = staging / "runs" / spec.key
        entries += [(e, run_dir) for e in read_index(run_dir)]
    entries.sort(key=lambda er: str(er[0]["id"]))
    partial = pb_dir.with_name(pb_dir.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    lines = []
    per_track: Counter[str] = Counter()
    per_track_requests: Counter[str] = Counter()
    for i, (e, run_dir) in enumerate(entries):
        shard = partial / f"{i // shard_size:03d}"
        if i % shard_size == 0:
            shard.mkdir()
        _link_or_copy(run_dir / "scenes" / f"{e['id']}.pb", shard / f"{e['id']}.pb")
        lines.append(json.dumps(e["tags"]))
        name = f"{e['tags']['track']}/{e['tags']['precipitation']}"
        per_track[name] += 1
        per_track_requests[name] += int(e["requests"])  # type: ignore[arg-type]
    if pb_dir.exists():
        shutil.rmtree(pb_dir)
    partial.rename(pb_dir)
    atomic_write_text(tags_file, "".join(line + "\n" for line in lines))
    return {
        "scenes": len(entries),
        "requests": sum(per_track_requests.values()),
        "by_track_precipitation": {k: {"scenes": per_track[k], "requests": per_track_requests[k]}
                                   for k in sorted(per_track)},
    }


def assemble_splits(root: Path, staging: Path, p: Preset, specs: list[RunSpec]) -> dict[str, dict[str, object]]:
    """Write the split folders and tags files under ``root`` from the runs ``specs`` committed in
    ``staging``; returns per-split counts."""
    return {split: assemble_folder(staging, [s for s in specs if s.split == split], root / f"{split}_pb",
                                   root / f"{split}_tags.txt", p.shard_size)
            for split in SPLITS}


def assemble_ladder(root: Path, staging: Path, p: Preset, specs: list[RunSpec]) -> dict[str, dict[str, object]]:
    """Write every ladder level's folder and ``ladder.json`` under ``root`` from the runs committed in
    ``staging``; returns per-level counts."""
    counts: dict[str, dict[str, object]] = {}
    for lv in LEVELS:
        level_root = root / LADDER_DIR / lv.folder
        counts[lv.folder] = assemble_folder(staging, [s for s in specs if s.split == lv.split],
                                            level_root / f"{EVALUATION_FOLDER}_pb",
                                            level_root / f"{EVALUATION_FOLDER}_tags.txt",
                                            p.shard_size)
    atomic_write_text(root / LADDER_DIR / LADDER_FILE, ladder_document(LEVELS))
    return counts


def ladder_section(counts: dict[str, dict[str, object]], summaries: list[dict],
                   districts: dict[str, dict]) -> dict[str, object]:
    """The manifest's ``ladder`` entry: per-level counts and rejections, the districts and runs used."""
    rejected: dict[str, Counter[str]] = {f: Counter() for f in counts}
    for r in summaries:
        rejected[r["split"].removeprefix("ladder-")].update(r["rejected"])
    used = sorted({r["district"] for r in summaries})
    return {
        "levels": counts,
        "rejections": {k: dict(sorted(c.items())) for k, c in rejected.items()},
        "districts": {name: districts[name] for name in used},
        "runs": [{k: r[k] for k in ("key", "district", "family", "seed", "scenes", "requests", "rejected")}
                 for r in summaries],
    }


def build_manifest(p: Preset, seed: int, workers: int, counts: dict[str, dict[str, object]],
                   summaries: list[dict], districts: dict[str, dict], wall_s: float) -> dict[str, object]:
    """``manifest.json`` of a generation: preset, seed, versions, counts, rejections, districts, runs
    and (the only part that differs between machines) timings."""
    import numpy
    import google.protobuf

    rejected: dict[str, Counter[str]] = {s: Counter() for s in SPLITS}
    sim_s = cut_s = 0.0
    for r in summaries:
        rejected[r["split"]].update(r["rejected"])
        sim_s += r["timings"]["demand_s"] + r["timings"]["simulate_s"]
        cut_s += r["timings"]["cut_s"]
    scenes = sum(int(c["scenes"]) for c in counts.values())  # type: ignore[call-overload]
    return {
        **provenance(),
        "data_version": DATA_VERSION,
        "preset": asdict(p),
        "seed": seed,
        "versions": {"sumo": sumo_version(), "numpy": numpy.__version__, "protobuf": google.protobuf.__version__,
                     "python": platform.python_version()},
        "splits": counts,
        "rejections": {s: dict(sorted(c.items())) for s, c in rejected.items()},
        "districts": {name: districts[name] for name in sorted({r["district"] for r in summaries})},
        "runs": [{k: r[k] for k in ("key", "district", "family", "seed", "scenes", "requests", "rejected", "timings")}
                 for r in summaries],
        # timings differ between machines and runs; nothing else in the folder does
        "timings": {
            "wall_s": round(wall_s, 1), "workers": workers, "simulate_s": round(sim_s, 1), "cut_s": round(cut_s, 1),
            "scenes_per_core_s": round(scenes / max(sim_s + cut_s, 1e-9), 2),
            "scenes_per_wall_s": round(scenes / max(wall_s, 1e-9), 2),
        },
    }
