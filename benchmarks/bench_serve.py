"""Figures of the challenge server: accepted uploads per second, scoring throughput, the board's latency.

    python benchmarks/bench_serve.py [--requests 100000] [--uploads 5] [--scored 10] [--workers 2]
                                     [--board-entries 1000] [--n-resamples 1000]

Starts ``bench serve`` (this checkout) on 127.0.0.1 in a temporary challenge folder and drives it over
HTTP, as a team does:

- uploads: the same ``--requests``-request ``.npz`` sent ``--uploads`` times, one after the other; each is
  received, checked against the ground truth and stored (the same bytes, so scored once);
- scoring: ``--scored`` distinct submissions sent at once, timed until the ``--workers`` workers have
  scored them all (submissions per minute);
- the board: ``--board-entries`` teams, each with a scored submission (rows added to the database, each
  naming one of the files scored above), then ``GET /`` and ``GET /api/leaderboard`` timed, with the
  server process's CPU seconds beside the wall time (a loaded machine stretches the wall time only):
  the first request waits for the record and its views to be built, the next ones reuse them until the
  shown entries change.

Prints the figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "tests" / "serve")]


def _files(folder: Path, n_requests: int, n_distinct: int) -> tuple[Path, Path, list[Path]]:
    """The ground truth, one large submission, and ``n_distinct`` submissions of the same requests."""
    import numpy as np
    from synthetic_submissions import synthetic_arrays

    sub, gt = synthetic_arrays(n_requests, 5, seed=0)
    np.savez(folder / "gt.npz", **gt)
    np.savez(folder / "large.npz", **sub)
    distinct = []
    for i in range(n_distinct):
        noisy = {**sub, "trajectories": sub["trajectories"] + np.float32(0.01 * (i + 1))}
        np.savez(folder / f"d{i}.npz", **noisy)
        distinct.append(folder / f"d{i}.npz")
    return folder / "gt.npz", folder / "large.npz", distinct


def _fill_board(root: Path, n_entries: int) -> None:
    """``n_entries`` teams, each with one scored row copied from a row the workers scored."""
    from sqlalchemy import insert, select

    from benchmark.serve.config import ServerConfig
    from benchmark.serve.db import connect, submissions
    from benchmark.serve.teams import add_team

    engine = connect(ServerConfig(root / "challenge").database_url())
    with engine.connect() as db:
        scored = [dict(r._mapping) for r in db.execute(select(submissions).where(submissions.c.status == "scored"))]
    rng = random.Random(0)
    for t in range(n_entries):
        team, _ = add_team(engine, f"board team {t}")
        row = {k: v for k, v in rng.choice(scored).items() if k != "id"}
        with engine.begin() as db:
            db.execute(insert(submissions).values(**{**row, "team_id": team.id}))
    engine.dispose()


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system) the process has used, its children not counted (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _timed(get, repeat: int, pid: int) -> tuple[list[float], list[float]]:
    """Wall seconds of each call, and the server process's CPU seconds during it (what a loaded machine
    does not inflate)."""
    times, cpu = [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), _cpu_s(pid)
        answer = get()
        times.append(time.perf_counter() - start)
        cpu.append(_cpu_s(pid) - start_cpu)
        answer.raise_for_status()
    return times, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--requests", type=int, default=100_000, help="requests of the submissions")
    parser.add_argument("--uploads", type=int, default=5, help="uploads of the large file")
    parser.add_argument("--scored", type=int, default=10, help="distinct submissions scored")
    parser.add_argument("--workers", type=int, default=2, help="scoring workers")
    parser.add_argument("--board-entries", type=int, default=1000, help="scored entries on the board")
    parser.add_argument("--n-resamples", type=int, default=1000, help="bootstrap resamples (bench leaderboard's)")
    args = parser.parse_args()

    import httpx
    from conftest_serve import Server, add_team, upload

    with tempfile.TemporaryDirectory(prefix="bench-serve-") as tmp:
        root = Path(tmp)
        (root / "challenge").mkdir()
        _, large, distinct = _files(root, args.requests, args.scored)
        token = add_team(root, "bench team")
        server = Server(root, "--workers", str(args.workers), "--n-resamples", str(args.n_resamples),
                        "--daily-submissions", str(10 * (args.uploads + args.scored)), "--daily-mb", "1e9",
                        "--max-upload-mb", "1e5").start()
        try:
            _report(server, token, large, distinct, root, args, httpx, upload)
        finally:
            server.stop()


def _report(server, token, large, distinct, root, args, httpx, upload) -> None:  # noqa: ANN001
    size_mb = large.stat().st_size / 1e6
    times = []
    for _ in range(args.uploads):
        start = time.perf_counter()
        answer = upload(server, token, large)
        times.append(time.perf_counter() - start)
        assert answer.status_code == 202, answer.text
    print(f"uploads: {args.requests} requests ({size_mb:.0f} MB): {1 / statistics.median(times):.2f} accepted "
          f"uploads/s (median {statistics.median(times):.2f} s each, best {min(times):.2f} s, {args.uploads} runs)")
    server.wait_scored(token, 1, timeout_s=3600)
    start = time.perf_counter()
    for path in distinct:
        assert upload(server, token, path).status_code == 202
    server.wait_scored(token, 1 + len(distinct), timeout_s=3600)
    minutes = (time.perf_counter() - start) / 60
    print(f"scoring: {len(distinct)} submissions of {args.requests} requests, {args.n_resamples} resamples, "
          f"{args.workers} workers: {len(distinct) / minutes:.1f} submissions/min")
    _fill_board(root, args.board_entries)
    for path in ("/", "/api/leaderboard"):
        (first,), (first_cpu,) = _timed(lambda: httpx.get(server.url + path, timeout=3600), 1, server.process.pid)
        warm, warm_cpu = _timed(lambda: httpx.get(server.url + path, timeout=3600), 5, server.process.pid)
        print(f"board: GET {path} with {args.board_entries} entries: first {first:.2f} s ({first_cpu:.2f} CPU s "
              f"in the server), then median {statistics.median(warm) * 1000:.0f} ms "
              f"({statistics.median(warm_cpu) * 1000:.0f} CPU ms)")


if __name__ == "__main__":
    main()
