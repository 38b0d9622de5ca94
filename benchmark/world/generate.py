"""Generating the simulated benchmark: plan, parallel runs, deterministic assembly, manifest.

Layout written under the root (the Shifts layout, readable by the official tools)::

    <root>/<split>_pb/<shard>/<scene_id>.pb    one serialized Scene per file
    <root>/<split>_tags.txt                     scene tags, one JSON line per scene in sorted file order
    <root>/manifest.json                        preset, seed, versions, counts, rejections, timings

Generation is resumable: districts and runs are committed one by one into ``<root>/.staging`` by atomic
renames; a rerun skips what is committed and redoes what was partial. The split folders are assembled
from the committed runs in sorted scene-id order, so an interrupted and resumed generation gives the
same bytes as an uninterrupted one (the manifest's timings aside). Each run is one SUMO process;
runs are spread over ``workers`` processes started with ``spawn``.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import platform
import shutil
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict
from pathlib import Path

from benchmark.errors import BenchmarkError
from benchmark.io import atomic_write_text
from benchmark.provenance import provenance
from benchmark.world.presets import DATA_VERSION, SPLITS, Preset, preset as get_preset
from benchmark.world.runs import RunSpec, derive_seed, execute_run, prepare_district, read_index
from benchmark.world.sumo_tools import sumo_version

log = logging.getLogger(__name__)

STAGING = ".staging"
MANIFEST = "manifest.json"
DEFAULT_SEED = 0

ProgressFn = Callable[[str, int, int], None]  # (stage, done, total)


class GenerationInterrupted(BenchmarkError):
    """Raised when generation stops early on request (``stop_after_runs``); rerun to resume."""


def plan_runs(p: Preset, seed: int) -> list[RunSpec]:
    """Every run of preset ``p`` with its seed derived from ``seed`` and the run's name."""
    return [RunSpec(split, track, w, d, i, derive_seed(seed, "run", split, track, d, w, i), record_s)
            for split, track, w, d, i, record_s in p.plan()]


def _check_plan(staging: Path, p: Preset, seed: int) -> None:
    plan_file = staging / "plan.json"
    plan = {"data_version": DATA_VERSION, "preset": asdict(p), "seed": seed}
    if plan_file.exists():
        found = json.loads(plan_file.read_text(encoding="utf-8"))
        if found != json.loads(json.dumps(plan)):
            raise BenchmarkError(
                f"{staging} holds an unfinished generation of preset {found['preset']['name']!r} seed "
                f"{found['seed']}; expected preset {p.name!r} seed {seed} (delete the folder to start over)"
            )
    else:
        atomic_write_text(plan_file, json.dumps(plan, indent=1) + "\n")


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def _assemble(root: Path, p: Preset, specs: list[RunSpec]) -> dict[str, dict[str, object]]:
    """Write the split folders and tags files from the committed runs; returns per-split counts."""
    staging = root / STAGING
    counts: dict[str, dict[str, object]] = {}
    for split in SPLITS:
        entries = []
        for spec in specs:
            if spec.split == split:
                run_dir = staging / "runs" / spec.key
                entries += [(e, run_dir) for e in read_index(run_dir)]
        entries.sort(key=lambda er: str(er[0]["id"]))
        final = root / f"{split}_pb"
        partial = root / f"{split}_pb.partial"
        shutil.rmtree(partial, ignore_errors=True)
        partial.mkdir()
        lines = []
        per_track: Counter[str] = Counter()
        per_track_requests: Counter[str] = Counter()
        for i, (e, run_dir) in enumerate(entries):
            shard = partial / f"{i // p.shard_size:03d}"
            if i % p.shard_size == 0:
                shard.mkdir()
            _link_or_copy(run_dir / "scenes" / f"{e['id']}.pb", shard / f"{e['id']}.pb")
            lines.append(json.dumps(e["tags"]))
            name = f"{e['tags']['track']}/{e['tags']['precipitation']}"
            per_track[name] += 1
            per_track_requests[name] += int(e["requests"])  # type: ignore[arg-type]
        if final.exists():
            shutil.rmtree(final)
        partial.rename(final)
        atomic_write_text(root / f"{split}_tags.txt", "".join(line + "\n" for line in lines))
        counts[split] = {
            "scenes": len(entries),
            "requests": sum(per_track_requests.values()),
            "by_track_precipitation": {k: {"scenes": per_track[k], "requests": per_track_requests[k]}
                                       for k in sorted(per_track)},
        }
    return counts


def _run_all(tasks: list[tuple[Callable[..., object], tuple[object, ...]]], workers: int,
             on_done: Callable[[object], None]) -> None:
    if workers <= 1:
        for fn, args in tasks:
            on_done(fn(*args))
        return
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        pending = {pool.submit(fn, *args) for fn, args in tasks}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    on_done(f.result())
        except BaseException:
            for f in pending:
                f.cancel()
            raise


def generate(
    preset: str | Preset = "default",
    root: str | os.PathLike[str] | None = None,
    seed: int = DEFAULT_SEED,
    workers: int | None = None,
    progress: ProgressFn | None = None,
    stop_after_runs: int | None = None,
) -> Path:
    """Generate (or finish generating) the simulated benchmark.

    Args:
        preset: a preset name (``tiny``, ``small``, ``default``) or instance.
        root: output folder; default :func:`default_root` of the preset.
        seed: global seed; the same seed gives byte-identical scene and tags files.
        workers: processes running simulations; default the number of CPU cores.
        progress: called as ``progress(stage, done, total)`` for stages ``districts``, ``runs``, ``assemble``.
        stop_after_runs: stop after committing this many new runs, raising
            :class:`GenerationInterrupted` (to test resumption); ``None`` runs to the end.

    Returns:
        The root folder.

    Raises:
        BenchmarkError: when the folder holds another preset's or seed's data, or SUMO fails.
    """
    p = get_preset(preset) if isinstance(preset, str) else preset
    out = Path(root) if root is not None else default_root(p.name)
    manifest = out / MANIFEST
    if manifest.exists():
        found = json.loads(manifest.read_text(encoding="utf-8"))
        if found.get("preset", {}).get("name") != p.name or found.get("seed") != seed:
            raise BenchmarkError(
                f"{out} already holds preset {found.get('preset', {}).get('name')!r} seed {found.get('seed')}; "
                f"asked for preset {p.name!r} seed {seed}"
            )
        return out
    workers = workers or os.cpu_count() or 1
    staging = out / STAGING
    staging.mkdir(parents=True, exist_ok=True)
    _check_plan(staging, p, seed)
    specs = plan_runs(p, seed)
    report = progress or (lambda stage, done, total: None)
    started = time.perf_counter()

    districts = sorted({(s.track, s.district) for s in specs})
    done_districts = [0]
    report("districts", 0, len(districts))

    def district_done(_: object) -> None:
        done_districts[0] += 1
        report("districts", done_districts[0], len(districts))

    _run_all([(prepare_district, (t, d, seed, staging)) for t, d in districts], workers, district_done)

    todo = [s for s in specs if not (staging / "runs" / s.key / "run.json").exists()]
    if stop_after_runs is not None:
        todo = todo[:stop_after_runs]
    done_runs = [len(specs) - len([s for s in specs if not (staging / "runs" / s.key / "run.json").exists()])]
    report("runs", done_runs[0], len(specs))

    def run_done(_: object) -> None:
        done_runs[0] += 1
        report("runs", done_runs[0], len(specs))

    _run_all([(execute_run, (s, p, staging)) for s in todo], workers, run_done)
    if done_runs[0] < len(specs):
        raise GenerationInterrupted(f"stopped after {done_runs[0]} of {len(specs)} runs; run again to resume")

    report("assemble", 0, 1)
    counts = _assemble(out, p, specs)
    report("assemble", 1, 1)
    summaries = [json.loads((staging / "runs" / s.key / "run.json").read_text(encoding="utf-8")) for s in specs]
    _write_manifest(out, p, seed, workers, counts, summaries, time.perf_counter() - started)
    shutil.rmtree(staging)
    return out


def _write_manifest(out: Path, p: Preset, seed: int, workers: int, counts: dict[str, dict[str, object]],
                    summaries: list[dict], wall_s: float) -> None:
    import numpy
    import google.protobuf

    rejected: dict[str, Counter[str]] = {s: Counter() for s in SPLITS}
    sim_s = cut_s = 0.0
    for r in summaries:
        rejected[r["split"]].update(r["rejected"])
        sim_s += r["timings"]["demand_s"] + r["timings"]["simulate_s"]
        cut_s += r["timings"]["cut_s"]
    scenes = sum(int(c["scenes"]) for c in counts.values())  # type: ignore[call-overload]
    manifest = {
        **provenance(),
        "data_version": DATA_VERSION,
        "preset": asdict(p),
        "seed": seed,
        "versions": {"sumo": sumo_version(), "numpy": numpy.__version__, "protobuf": google.protobuf.__version__,
                     "python": platform.python_version()},
        "splits": counts,
        "rejections": {s: dict(sorted(c.items())) for s, c in rejected.items()},
        "runs": [{k: r[k] for k in ("key", "district", "family", "seed", "scenes", "requests", "rejected", "timings")}
                 for r in summaries],
        # timings differ between machines and runs; nothing else in the folder does
        "timings": {
            "wall_s": round(wall_s, 1), "workers": workers, "simulate_s": round(sim_s, 1), "cut_s": round(cut_s, 1),
            "scenes_per_core_s": round(scenes / max(sim_s + cut_s, 1e-9), 2),
            "scenes_per_wall_s": round(scenes / max(wall_s, 1e-9), 2),
        },
    }
    atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=1) + "\n")


def default_root(preset: str) -> Path:
    """``$XDG_CACHE_HOME/shifts-bench/<preset>-v<DATA_VERSION>`` (``~/.cache`` when XDG_CACHE_HOME is unset)."""
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "shifts-bench" / f"{preset}-v{DATA_VERSION}"


def ensure_benchmark(
    preset: str = "default", root: str | os.PathLike[str] | None = None, workers: int | None = None, progress: bool = True
) -> Path:
    """The folder of the simulated benchmark ``preset``, generating it on first use.

    Args:
        preset: ``tiny``, ``small`` or ``default``.
        root: folder to use; default :func:`default_root`.
        workers: processes for a generation; default the number of cores.
        progress: show rich progress bars on stderr while generating.

    Returns:
        The folder, holding ``manifest.json`` and the three splits.
    """
    out = Path(root) if root is not None else default_root(preset)
    if (out / MANIFEST).exists():
        return out
    log.warning("generating the simulated benchmark %r into %s (first use)", preset, out)
    if not progress:
        return generate(preset, out, workers=workers)
    from benchmark.world.progress import rich_progress

    with rich_progress() as report:
        return generate(preset, out, workers=workers, progress=report)
