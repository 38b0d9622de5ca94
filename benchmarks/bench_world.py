"""Generation speed of the simulated benchmark, locally and through the distributed engine, and the
projected cost of a preset on N cores.

    python benchmarks/bench_world.py --preset small --workers 2        # local processes: scenes/s per core
    python benchmarks/bench_world.py --preset tiny --cluster-speedup   # 1, then 2 local Dask workers: the ratio
    python benchmarks/bench_world.py --project large --cores 64 \\
        --reference ~/.cache/shifts-bench/default-v2/manifest.json    # projection (prepares 4 districts to time them)

Run from the repository root with it on the path (``PYTHONPATH=.``) to measure this checkout. Prints
figures only. CPU-seconds (this process and its finished children: workers, SUMO) are printed beside wall
seconds: on a machine shared with other work the wall time says little and the CPU time is the cost.

The projection takes every run of the target preset's plan, prices it at the mean core-seconds, scenes
and requests of the reference manifest's runs of the same (split, city, weather) and recorded length
(every run of ``large`` has one there: it is the default's plan with 25 times the runs), adds the
measured cost of preparing a district times the target's districts, and divides by the cores. It
assumes the cores are as fast as those of the reference generation and the tasks spread evenly
(thousands of tasks of seconds each on tens of cores); the assembly on the client (one hard link per
scene) is timed separately and added as it is.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from benchmark.world.generate import generate, plan_runs
from benchmark.world.presets import SPLITS, preset as get_preset


def _cpu_s() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


class _Stages:
    """A progress callback that notes when each stage starts and ends (wall seconds)."""

    def __init__(self) -> None:
        self.first: dict[str, float] = {}
        self.last: dict[str, float] = {}
        self.total: dict[str, int] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        now = time.perf_counter()
        self.first.setdefault(stage, now)
        self.last[stage], self.total[stage] = now, total

    def line(self) -> str:
        return ", ".join(f"{s} {self.last[s] - self.first[s]:.1f} s ({self.total[s]})" for s in self.first)


def _one(preset: str, root: Path, workers: int | None = None, cluster: str | None = None) -> dict:
    stages = _Stages()
    cpu0, t0 = _cpu_s(), time.perf_counter()
    generate(preset, root, workers=workers, cluster=cluster, progress=stages)
    wall = time.perf_counter() - t0
    m = json.loads((root / "manifest.json").read_text())
    return {"wall": wall, "cpu0": cpu0, "stages": stages, "manifest": m,
            "scenes": sum(s["scenes"] for s in m["splits"].values()),
            "requests": sum(s["requests"] for s in m["splits"].values())}


def local(preset: str, workers: int | None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        r = _one(preset, Path(tmp) / "bench", workers=workers)
        cpu = _cpu_s() - r["cpu0"]
    t = r["manifest"]["timings"]
    print(f"preset {preset}: {r['scenes']} scenes, {r['requests']} requests in {r['wall']:.1f} s wall on "
          f"{t['workers']} workers, {cpu:.0f} CPU-seconds; stages: {r['stages'].line()}")
    print(f"simulation {t['simulate_s']} s, cutting {t['cut_s']} s (summed over runs)")
    print(f"{t['scenes_per_core_s']} scenes/s per core (runs only), {r['scenes'] / cpu:.2f} scenes per CPU-second "
          f"(everything), {r['scenes'] / r['wall']:.1f} scenes/s wall")


def cluster_speedup(preset: str) -> None:
    """The same preset generated through a local Dask cluster of 1, then 2 worker processes."""
    from distributed import LocalCluster

    walls = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in (1, 2):
            cpu0 = _cpu_s()
            with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None) as lc:
                r = _one(preset, Path(tmp) / f"w{n}", cluster=lc.scheduler_address)
            cpu = _cpu_s() - cpu0  # the workers have ended: their CPU time (and SUMO's) is counted
            walls[n] = r["wall"]
            print(f"{n} Dask worker{'s' if n > 1 else ''}: {r['scenes']} scenes in {r['wall']:.1f} s wall, "
                  f"{cpu:.0f} CPU-seconds ({r['scenes'] / cpu:.2f} scenes per CPU-second, "
                  f"{r['manifest']['timings']['scenes_per_core_s']} per second of the runs' wall time); "
                  f"stages: {r['stages'].line()}")
        tags = {n: [(Path(tmp) / f"w{n}" / f"{s}_tags.txt").read_bytes() for s in SPLITS] for n in (1, 2)}
    same = tags[1] == tags[2]
    print(f"speed-up 1 -> 2 workers: x{walls[1] / walls[2]:.2f} (wall); tags files identical: {same}")


def _group(split: str, track: str, precipitation: str, record_s: float) -> tuple:
    return split, track, precipitation, round(record_s, 3)


def _district_core_s(n: int) -> float:
    """CPU-seconds (with SUMO's netgenerate/netconvert) of preparing ``n`` Moscow districts, one at a time."""
    from benchmark.world.runs import prepare_district

    with tempfile.TemporaryDirectory() as tmp:
        cpu0 = _cpu_s()
        for d in range(n):
            prepare_district("Moscow", d, 0, Path(tmp))
        return (_cpu_s() - cpu0) / n


def _assembly_s_per_scene(n: int = 2000) -> float:
    """Wall seconds per scene of what the client does per scene when assembling: a hard link and a line."""
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "src", Path(tmp) / "dst"
        src.mkdir()
        dst.mkdir()
        for i in range(n):
            (src / f"{i}.pb").write_bytes(b"x" * 1000)
        t0 = time.perf_counter()
        for i in range(n):
            os.link(src / f"{i}.pb", dst / f"{i}.pb")
            json.dumps({"id": i, "track": "Moscow"})
        return (time.perf_counter() - t0) / n


def project(target: str, cores: int, reference: Path, district_samples: int) -> None:
    ref = json.loads(reference.read_text())
    ref_preset = get_preset(ref["preset"]["name"])
    runs = {r["key"]: r for r in ref["runs"]}
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for spec in plan_runs(ref_preset, ref["seed"]):
        if spec.key in runs:
            groups[_group(spec.split, spec.track, spec.precipitation, spec.record_s)].append(runs[spec.key])
    p = get_preset(target)
    specs = plan_runs(p, 0)
    core_s = 0.0
    scenes: dict[str, float] = defaultdict(float)
    requests: dict[str, float] = defaultdict(float)
    for spec in specs:
        g = groups.get(_group(spec.split, spec.track, spec.precipitation, spec.record_s))
        if not g:
            raise SystemExit(f"the reference {reference} has no run like {spec.key} ({spec.record_s} s recorded)")
        core_s += statistics.fmean(sum(r["timings"].values()) for r in g)
        scenes[spec.split] += statistics.fmean(r["scenes"] for r in g)
        requests[spec.split] += statistics.fmean(r["requests"] for r in g)
    districts = len({(s.track, s.district) for s in specs})
    per_district = _district_core_s(district_samples)
    per_scene = _assembly_s_per_scene()
    total_scenes = sum(scenes.values())
    wall = (core_s + districts * per_district) / cores + total_scenes * per_scene
    print(f"PROJECTION for preset {target} from {reference} (preset {ref_preset.name}, its runs' timings on the "
          f"machine that generated it, {ref['timings']['workers']} workers):")
    for split in SPLITS:
        print(f"  {split}: {len([s for s in specs if s.split == split])} runs, about {scenes[split]:,.0f} scenes, "
              f"{requests[split]:,.0f} requests")
    print(f"  runs: {len(specs)}, {core_s:,.0f} core-seconds (mean per run of the same kind in the reference)")
    print(f"  districts: {districts} x {per_district:.2f} core-seconds (measured here on {district_samples} Moscow "
          f"districts) = {districts * per_district:,.0f} core-seconds")
    print(f"  assembly on the client: {total_scenes:,.0f} scenes x {per_scene * 1e6:.0f} us (hard link + line, "
          f"measured here on a local disk) = {total_scenes * per_scene:.0f} s")
    print(f"  projected wall time on {cores} cores: {wall:,.0f} s = {wall / 3600:.2f} h "
          f"(perfect spreading of the tasks assumed)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="small")
    parser.add_argument("--workers", type=int, default=None, help="local processes (default: one per core)")
    parser.add_argument("--cluster-speedup", action="store_true",
                        help="generate PRESET through a local Dask cluster of 1 and then 2 workers")
    parser.add_argument("--project", metavar="PRESET", help="project the cost of this preset instead")
    parser.add_argument("--cores", type=int, default=64, help="with --project: cores of the cluster")
    parser.add_argument("--reference", type=Path, help="with --project: manifest.json of a generated preset")
    parser.add_argument("--district-samples", type=int, default=4, help="with --project: districts to time")
    args = parser.parse_args()
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start")
    if args.project:
        if args.reference is None:
            raise SystemExit("--project needs --reference MANIFEST")
        project(args.project, args.cores, args.reference.expanduser(), args.district_samples)
    elif args.cluster_speedup:
        cluster_speedup(args.preset)
    else:
        local(args.preset, args.workers)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
