"""The queue as it runs: many uploads at once, a server or a worker killed mid-scoring, a second server."""

from __future__ import annotations

import os
import signal
import sqlite3
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
from conftest_serve import Server, add_team, bench, make_ground_truth, noisy_submission, upload

N_UPLOADS, N_TEAMS, N_DISTINCT = 20, 4, 6
SLOW_RESAMPLES = "4000"  # scoring takes seconds: long enough to be caught in the middle


def _rows(root):
    with sqlite3.connect(f"file:{root / 'challenge' / 'server' / 'serve.sqlite'}?mode=ro", uri=True) as db:
        return db.execute("SELECT id, status, worker, sha256 FROM submissions ORDER BY id").fetchall()


def _wait(predicate, timeout_s: float, what: str, log=None):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"{what} not within {timeout_s} s" + (f":\n{log.read_text()}" if log else ""))


def test_twenty_uploads_at_once_are_all_stored_each_file_scored_once_and_the_board_right(challenge):
    from benchmark.formats import save_submission

    gt = make_ground_truth()
    for i in range(N_DISTINCT):
        save_submission(noisy_submission(gt, 0.2 + 0.3 * i, seed=200 + i, metadata={"method": f"m{i}"}),
                        challenge / "subs" / f"d{i}.npz")
    tokens = [add_team(challenge, f"team {t}") for t in range(N_TEAMS)]
    jobs = [(tokens[i % N_TEAMS], challenge / "subs" / f"d{i % N_DISTINCT}.npz") for i in range(N_UPLOADS)]
    server = Server(challenge, "--workers", "2", "--daily-submissions", "10").start()
    try:
        with ThreadPoolExecutor(max_workers=N_UPLOADS) as pool:
            answers = list(pool.map(lambda job: upload(server, *job), jobs))
        assert [a.status_code for a in answers] == [202] * N_UPLOADS, [a.text for a in answers]
        _wait(lambda: all(r[1] == "scored" for r in _rows(challenge)), 300, "scoring", server.log)
        record = httpx.get(server.url + "/api/leaderboard", timeout=60).json()
    finally:
        server.stop()
    assert len(_rows(challenge)) == N_UPLOADS
    cache = challenge / "challenge" / "server" / "cache"
    assert len([p for p in cache.iterdir() if (p / "result.json").is_file()]) == N_DISTINCT
    files = [p for p in (challenge / "challenge" / "server" / "files").rglob("*.npz")]
    assert len(files) == N_DISTINCT
    # upload i is team i % 4's file i % 6, of noise 0.2 + 0.3 * (i % 6): a team's best is its least noisy file
    sent = {f"team {t}": [i % N_DISTINCT for i in range(N_UPLOADS) if i % N_TEAMS == t] for t in range(N_TEAMS)}
    best = {e["entry_id"]: e["metadata"]["method"] for e in record["entries"]}
    assert best == {team: f"m{min(files)}" for team, files in sent.items()}
    full = [row["entry_id"] for row in record["tables"]["full"]["rows"]]
    assert [best[team] for team in full] == sorted(best.values())


def test_a_server_killed_mid_scoring_loses_nothing_and_resumes_the_queue(challenge):
    token = add_team(challenge, "alpha")
    server = Server(challenge, "--n-resamples", SLOW_RESAMPLES).start()
    answers = [upload(server, token, challenge / "subs" / name) for name in ("s0.npz", "s1.npz")]
    assert [a.status_code for a in answers] == [202, 202]
    _wait(lambda: any(r[1] == "scoring" for r in _rows(challenge)), 120, "a row being scored", server.log)
    server.kill(signal.SIGKILL)  # the server and its workers, mid-scoring
    assert {r[1] for r in _rows(challenge)} <= {"queued", "scoring", "scored"}
    again = Server(challenge, "--n-resamples", SLOW_RESAMPLES)
    again.port, again.url = server.port, server.url
    again.start()
    try:
        rows = again.wait_scored(token, 2, timeout_s=300)
    finally:
        again.stop()
    assert [r["status"] for r in rows] == ["scored", "scored"]
    assert all(r["score_r_auc_cnll"] is not None for r in rows)


def test_a_worker_killed_mid_scoring_is_replaced_and_its_job_finished(challenge):
    token = add_team(challenge, "alpha")
    server = Server(challenge, "--n-resamples", SLOW_RESAMPLES).start()
    try:
        assert upload(server, token, challenge / "subs" / "s0.npz").status_code == 202
        worker = _wait(lambda: next((r[2] for r in _rows(challenge) if r[1] == "scoring"), None), 120,
                       "a row being scored", server.log)
        os.kill(int(worker.rsplit(":", 1)[1]), signal.SIGKILL)
        (row,) = server.wait_scored(token, 1, timeout_s=300)
        health = httpx.get(server.url + "/health", timeout=10).json()
    finally:
        server.stop()
    assert row["status"] == "scored" and health["workers"] == 1
    assert "requeued" in server.log.read_text()


def test_a_second_server_on_the_same_database_stops_with_a_clear_error(challenge):
    token = add_team(challenge, "alpha")
    server = Server(challenge).start()
    try:
        out = bench("serve", str(challenge / "challenge"), "-g", str(challenge / "gt.npz"), "--port", "1",
                    "--host", "127.0.0.1", cwd=challenge)
        still = upload(server, token, challenge / "subs" / "s0.npz")
    finally:
        server.stop()
    assert out.returncode == 2 and "Traceback" not in out.stderr
    (line,) = out.stderr.strip().splitlines()
    assert line.startswith("error: the database ") and "in use by another server (process " in line
    assert still.status_code == 202
    with sqlite3.connect(challenge / "challenge" / "server" / "serve.sqlite") as db:
        assert db.execute("PRAGMA integrity_check").fetchone() == ("ok",)
