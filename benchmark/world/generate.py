"""Generating the simulated benchmark: the plan, the runs in parallel, then the assembly (:mod:`benchmark.world.assemble`).

Layout written under the root (the Shifts layout, readable by the official tools)::

    <root>/<split>_pb/<shard>/<scene_id>.pb    one serialized Scene per file
    <root>/<split>_tags.txt                     scene tags, one JSON line per scene in sorted file order
    <root>/manifest.json                        preset, seed, versions, counts, rejections, timings

Generation is resumable: districts and runs are committed one by one into ``<root>/.staging`` by atomic
renames; a rerun skips what is committed and redoes what was partial. The split folders are assembled
from the committed runs in sorted scene-id order, so an interrupted and resumed generation gives the
same bytes as an uninterrupted one (the manifest's timings aside). Each run is one SUMO process;
runs are spread over ``workers`` processes started with ``spawn`` (:mod:`benchmark.pools`: a script that
generates must do so under ``if __name__ == "__main__":``, else it is told so), or over the workers of a
Dask cluster (``cluster``, :mod:`benchmark.world.cluster`) with the same tasks and the same bytes.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Executor, wait
from dataclasses import asdict
from pathlib import Path

from benchmark.errors import BenchmarkError
from benchmark.io import atomic_write_text, exclusive_lock
from benchmark.pools import WorkersDidNotStart, process_pool, stop_reimported_main
from benchmark.world.assemble import assemble_folder, assemble_ladder, assemble_splits, build_manifest, ladder_section
from benchmark.world.ladder import LADDER_DIR, LADDER_FILE, ladder_plan
from benchmark.world.presets import DATA_VERSION, SPLITS, Preset, preset as get_preset
from benchmark.world.progress import ProgressFn, rich_progress
from benchmark.world.runs import RunSpec, derive_seed, execute_run, prepare_district, read_district

log = logging.getLogger(__name__)

STAGING = ".staging"
LOCK_FILE = ".generate.lock"
MANIFEST = "manifest.json"
DEFAULT_SEED = 0


class GenerationInterrupted(BenchmarkError):
    """Raised when generation stops early on request (``stop_after_runs``); rerun to resume."""


def plan_runs(p: Preset, seed: int, ladder: bool = False) -> list[RunSpec]:
    """Every run of preset ``p`` (and of its shift ladder) with its seed derived from ``seed`` and the run's name."""
    plan = p.plan() + (ladder_plan(p) if ladder else [])
    return [RunSpec(split, track, w, d, i, derive_seed(seed, "run", split, track, d, w, i), record_s)
            for split, track, w, d, i, record_s in plan]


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


def _run_all(tasks: list[tuple[Callable[..., object], tuple[object, ...]]], workers: int,
             on_done: Callable[[object], None], executor: Executor | None = None) -> None:
    """Run ``tasks`` on ``executor`` (a cluster's), else in ``workers`` local processes; on an error or an
    interrupt the runs still going are stopped, not waited for."""
    if executor is not None:
        _drain(executor, tasks, on_done, cancel=True)
        return
    if workers <= 1:
        for fn, args in tasks:
            on_done(fn(*args))
        return
    with process_pool(workers, spawn=True) as pool:
        _drain(pool, tasks, on_done)


def _drain(pool: Executor, tasks: list[tuple[Callable[..., object], tuple[object, ...]]],
           on_done: Callable[[object], None], cancel: bool = False) -> None:
    """Submit every task and hand each result to ``on_done`` as it comes; on an error, cancel the
    pending ones when ``cancel`` (a local pool terminates its workers instead: :mod:`benchmark.pools`)."""
    pending = {pool.submit(fn, *args) for fn, args in tasks}
    try:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                on_done(f.result())
    except BaseException:
        if cancel:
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
    ladder: bool = False,
    cluster: str | None = None,
) -> Path:
    """Generate (or finish generating) the simulated benchmark.

    Args:
        preset: a preset name (``tiny``, ``small``, ``default``, ``large``) or instance.
        root: output folder; default :func:`default_root` of the preset.
        seed: global seed; the same seed gives byte-identical scene and tags files.
        workers: processes running simulations (at least 1); default the number of CPU cores.
        progress: called as ``progress(stage, done, total)`` for stages ``districts``, ``runs``, ``assemble``.
        stop_after_runs: stop after committing this many new runs, raising
            :class:`GenerationInterrupted` (to test resumption); ``None`` runs to the end.
        ladder: also write the shift-severity ladder (:mod:`benchmark.world.ladder`) under
            ``<root>/ladder``; a finished folder without one gets it added, its splits untouched.
        cluster: run the simulations on the workers of this Dask scheduler (an address such as
            ``tcp://host:8786``, a scheduler file, or ``"auto"`` for Dask's configured one) instead of
            local processes; ``root`` must then be on storage every worker reaches at the same path.
            The bytes are those of a local generation. Needs the ``cluster`` extra.

    Returns:
        The root folder.

    Raises:
        BenchmarkError: when the folder holds another preset's or seed's data, ``workers`` is below 1, or
            SUMO fails; with ``cluster``, when ``workers`` is given too, the scheduler cannot be reached, or
            a worker cannot see the folder or runs other versions (:mod:`benchmark.world.cluster`).
        WorkersDidNotStart: the calling script starts the generation outside its ``__main__`` block (or
            was read from standard input); a folder this call made is removed again.

    Two processes may ask for the same folder at once: the folder is locked while it is generated,
    the second waits (and says so in the log) and then returns the finished folder.
    """
    p = get_preset(preset) if isinstance(preset, str) else preset
    # absolute: the SUMO tools run in folders of their own and read the paths they are given
    out = Path(root).absolute() if root is not None else default_root(p.name)
    if cluster is not None and workers is not None:
        raise BenchmarkError(f"workers={workers} and cluster={cluster!r} exclude each other: on a cluster its "
                             "workers run the simulations")
    if workers is not None and workers < 1:
        raise BenchmarkError(f"workers must be at least 1; got {workers}")
    if _finished(out, p, seed, ladder):
        return out
    stop_reimported_main()  # before the lock, which the parent of a worker re-running the script holds
    created = not out.exists()

    def waiting(holder: str) -> None:
        log.warning("%s is being generated by %s; waiting for it to finish", out, holder)

    # one generation per folder: a second process waits, then finds the folder finished (or resumes it)
    with exclusive_lock(out / LOCK_FILE, on_wait=waiting):
        try:
            return _generate_locked(p, out, seed, workers, progress, stop_after_runs, ladder, cluster)
        except WorkersDidNotStart:
            if created:  # nothing was simulated: leave no half-made folder
                shutil.rmtree(out, ignore_errors=True)
            raise


def _generate_locked(p: Preset, out: Path, seed: int, workers: int | None, progress: ProgressFn | None,
                     stop_after_runs: int | None, ladder: bool, cluster: str | None) -> Path:
    """:func:`generate` under the folder's lock: locally, or on the cluster's workers."""
    if _finished(out, p, seed, ladder):
        return out
    if cluster is None:
        return _generate(p, out, seed, workers, progress, stop_after_runs, ladder)
    from benchmark.world.cluster import connect

    with connect(cluster, out / STAGING) as (executor, threads):
        if not threads:
            log.warning("no worker is connected to %s yet; the tasks wait for workers", cluster)
        return _generate(p, out, seed, threads, progress, stop_after_runs, ladder, executor)


def generate_split(
    preset: str | Preset,
    root: str | os.PathLike[str],
    split: str = "evaluation",
    seed: int = DEFAULT_SEED,
    workers: int | None = None,
) -> Path:
    """Generate one canonical split of a preset alone: the same bytes as that split of a full
    :func:`generate` with the same seed (each run and district is seeded by its own name), in a
    fraction of the time, for checks that need one split (e.g. the reference entries' scores).

    Writes ``<root>/<split>_pb`` and ``<root>/<split>_tags.txt`` and no manifest (the folder is not a
    full benchmark; the data readers take it as a folder with that one split).

    Args:
        preset: a preset name or instance.
        root: output folder (created).
        split: ``train``, ``development`` or ``evaluation``.
        seed: global seed.
        workers: processes running simulations; default the number of CPU cores.

    Returns:
        The root folder.
    """
    stop_reimported_main()
    p = get_preset(preset) if isinstance(preset, str) else preset
    if split not in SPLITS:
        raise BenchmarkError(f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
    out = Path(root).absolute()
    tags = out / f"{split}_tags.txt"
    with exclusive_lock(out / LOCK_FILE):
        if tags.exists() and (out / f"{split}_pb").is_dir():
            return out
        staging = out / STAGING
        staging.mkdir(parents=True, exist_ok=True)
        _check_plan(staging, dataclasses.replace(p, name=f"{p.name}:{split}"), seed)
        specs = [s for s in plan_runs(p, seed) if s.split == split]
        workers = workers or os.cpu_count() or 1
        _run_all([(prepare_district, (t, d, seed, staging)) for t, d in sorted({(s.track, s.district) for s in specs})],
                 workers, lambda _: None)
        todo = [s for s in specs if not (staging / "runs" / s.key / "run.json").exists()]
        _run_all([(execute_run, (s, p, staging)) for s in todo], workers, lambda _: None)
        assemble_folder(staging, specs, out / f"{split}_pb", tags, p.shard_size)
        shutil.rmtree(staging)
    return out


def _finished(out: Path, p: Preset, seed: int, ladder: bool) -> bool:
    """Whether ``out`` holds a finished generation of ``p`` and ``seed`` (with the ladder if asked for)."""
    manifest = out / MANIFEST
    if not manifest.exists():
        return False
    found = json.loads(manifest.read_text(encoding="utf-8"))
    if found.get("preset", {}).get("name") != p.name or found.get("seed") != seed:
        raise BenchmarkError(
            f"{out} already holds preset {found.get('preset', {}).get('name')!r} seed {found.get('seed')}; "
            f"asked for preset {p.name!r} seed {seed}"
        )
    return not ladder or (out / LADDER_DIR / LADDER_FILE).exists()


def _generate(p: Preset, out: Path, seed: int, workers: int | None, progress: ProgressFn | None,
              stop_after_runs: int | None, ladder: bool, executor: Executor | None = None) -> Path:
    """The body of :func:`generate`, run under the folder's lock."""
    manifest = out / MANIFEST
    splits_done = manifest.exists()
    workers = workers or os.cpu_count() or 1
    staging = out / STAGING
    staging.mkdir(parents=True, exist_ok=True)
    _check_plan(staging, p, seed)
    specs = plan_runs(p, seed, ladder)
    if splits_done:  # only the ladder is missing
        specs = [s for s in specs if s.split not in SPLITS]
    report = progress or (lambda stage, done, total: None)
    started = time.perf_counter()

    districts = sorted({(s.track, s.district) for s in specs})
    done_districts = [0]
    report("districts", 0, len(districts))

    def district_done(_: object) -> None:
        done_districts[0] += 1
        report("districts", done_districts[0], len(districts))

    _run_all([(prepare_district, (t, d, seed, staging)) for t, d in districts], workers, district_done, executor)

    todo = [s for s in specs if not (staging / "runs" / s.key / "run.json").exists()]
    if stop_after_runs is not None:
        todo = todo[:stop_after_runs]
    done_runs = [len(specs) - len([s for s in specs if not (staging / "runs" / s.key / "run.json").exists()])]
    report("runs", done_runs[0], len(specs))

    def run_done(_: object) -> None:
        done_runs[0] += 1
        report("runs", done_runs[0], len(specs))

    _run_all([(execute_run, (s, p, staging)) for s in todo], workers, run_done, executor)
    if done_runs[0] < len(specs):
        raise GenerationInterrupted(f"stopped after {done_runs[0]} of {len(specs)} runs; run again to resume")

    report("assemble", 0, 1)
    summaries = [json.loads((staging / "runs" / s.key / "run.json").read_text(encoding="utf-8")) for s in specs]
    drawn = {name: asdict(read_district(staging, name)) for name in sorted({s.district_name for s in specs})}
    if splits_done:
        found = json.loads(manifest.read_text(encoding="utf-8"))
    else:
        canonical = [s for s in specs if s.split in SPLITS]
        found = build_manifest(p, seed, workers, assemble_splits(out, staging, p, canonical),
                               [r for r in summaries if r["split"] in SPLITS], drawn, time.perf_counter() - started)
    if ladder:
        found["ladder"] = ladder_section(assemble_ladder(out, staging, p, specs),
                                         [r for r in summaries if r["split"] not in SPLITS], drawn)
    atomic_write_text(manifest, json.dumps(found, indent=1) + "\n")
    report("assemble", 1, 1)
    shutil.rmtree(staging)
    return out


def default_root(preset: str) -> Path:
    """``$XDG_CACHE_HOME/shifts-bench/<preset>-v<DATA_VERSION>`` (``~/.cache`` when XDG_CACHE_HOME is unset)."""
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "shifts-bench" / f"{preset}-v{DATA_VERSION}"


def ensure_benchmark(
    preset: str = "default", root: str | os.PathLike[str] | None = None, workers: int | None = None,
    progress: bool = True, ladder: bool = False,
) -> Path:
    """The folder of the simulated benchmark ``preset``, generating it on first use.

    Args:
        preset: ``tiny``, ``small`` or ``default``.
        root: folder to use; default :func:`default_root`.
        workers: processes for a generation; default the number of cores.
        progress: show rich progress bars on stderr while generating.
        ladder: also make sure the shift-severity ladder is there (added to a finished folder).

    Returns:
        The folder, holding ``manifest.json`` and the three splits (and ``ladder/``).

    Raises:
        WorkersDidNotStart: a generation is needed and the calling script asks for it outside its
            ``if __name__ == "__main__":`` block (see :func:`generate`).
    """
    out = Path(root).absolute() if root is not None else default_root(preset)
    if (out / MANIFEST).exists() and (not ladder or (out / LADDER_DIR / LADDER_FILE).exists()):
        return out
    stop_reimported_main()
    log.warning("generating the simulated benchmark %r%s into %s (first use)", preset,
                " with its shift ladder" if ladder else "", out)
    if not progress:
        return generate(preset, out, workers=workers, ladder=ladder)
    with rich_progress() as report:
        return generate(preset, out, workers=workers, progress=report, ladder=ladder)
