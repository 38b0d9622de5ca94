"""Helpers of the server tests: ``bench serve`` in a subprocess on 127.0.0.1, driven over HTTP."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("starlette")
pytest.importorskip("uvicorn")
httpx = pytest.importorskip("httpx")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "leaderboard"))
from lb_constructed import make_ground_truth, noisy_submission  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
HOST = "127.0.0.1"  # never any other address
START_TIMEOUT_S = 300  # a bound, not a timing: a loaded machine starts Python slowly


def bench(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """Run ``bench`` with this checkout first on the path."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "benchmark", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120)


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


class Server:
    """One ``bench serve`` process (in its own process group, with its workers)."""

    def __init__(self, root: Path, *extra: str) -> None:
        self.root, self.extra = root, extra
        self.port = free_port()
        self.url = f"http://{HOST}:{self.port}"
        self.process: subprocess.Popen | None = None
        self.log = root / f"server-{self.port}.log"

    def start(self, wait: bool = True) -> Server:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        phases = (self.root / "challenge" / "phases.toml").is_file()  # else one phase of gt.npz
        args = [sys.executable, "-m", "benchmark", "serve", str(self.root / "challenge"),
                *([] if phases else ["-g", str(self.root / "gt.npz")]), "--host", HOST, "--port", str(self.port),
                "--n-resamples", "50", "--workers", "1", *self.extra]
        self.process = subprocess.Popen(args, cwd=self.root, env=env, stdout=open(self.log, "w"),
                                        stderr=subprocess.STDOUT, start_new_session=True)
        if wait:
            self.wait_healthy()
        return self

    def wait_healthy(self) -> None:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise AssertionError(f"server exited with {self.process.returncode}:\n{self.log.read_text()}")
            try:
                if httpx.get(self.url + "/health", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise AssertionError(f"server did not start in {START_TIMEOUT_S} s:\n{self.log.read_text()}")

    def kill(self, sig: int = signal.SIGKILL) -> None:
        """Signal the whole process group (the server and its workers) and wait for the server."""
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, sig)
            self.process.wait(timeout=30)
        if sig == signal.SIGKILL:  # the workers too, before a restart
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                try:
                    os.killpg(self.process.pid, 0)
                except ProcessLookupError:
                    return
                time.sleep(0.1)

    def stop(self) -> None:
        self.kill(signal.SIGTERM)

    def wait_scored(self, token: str, n: int, timeout_s: float = 120) -> list[dict]:
        """The team's submissions once ``n`` of them are scored or rejected by a worker."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            rows = httpx.get(self.url + "/api/submissions", headers=auth(token), timeout=10).json()["submissions"]
            if sum(r["status"] in ("scored", "rejected") for r in rows) >= n:
                return rows
            time.sleep(0.3)
        raise AssertionError(f"not scored in {timeout_s} s: {rows}\n{self.log.read_text()}")


def auth(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def add_team(root: Path, name: str, cli: bool = False) -> str:
    """A new team's token (added in this process, or with ``bench serve admin add-team`` when ``cli``)."""
    if cli:
        out = bench("serve", "admin", "add-team", str(root / "challenge"), name, cwd=root)
        assert out.returncode == 0, out.stderr
        return out.stdout.strip().splitlines()[-1]
    from benchmark.serve.config import ServerConfig
    from benchmark.serve.db import connect
    from benchmark.serve.teams import add_team as add

    engine = connect(ServerConfig(root / "challenge").database_url())
    try:
        return add(engine, name)[1]
    finally:
        engine.dispose()


def upload(server: Server, token: str | None, path: Path, name: str | None = None) -> httpx.Response:
    headers = auth(token) if token else {}
    with open(path, "rb") as f:
        return httpx.post(server.url + "/api/submissions", headers=headers, timeout=60,
                          files={"file": (name or path.name, f, "application/octet-stream")})


@pytest.fixture
def challenge(tmp_path: Path) -> Path:
    """A challenge folder, its ground truth (gt.npz) and submissions of three noise levels (subs/)."""
    from benchmark.formats import save_ground_truth, save_submission

    gt = make_ground_truth()
    save_ground_truth(gt, tmp_path / "gt.npz")
    (tmp_path / "challenge").mkdir()
    (tmp_path / "subs").mkdir()
    for i, noise in enumerate((0.1, 0.6, 2.5)):
        save_submission(noisy_submission(gt, noise, seed=100 + i, metadata={"method": f"noise {noise}"}),
                        tmp_path / "subs" / f"s{i}.npz")
    return tmp_path


@pytest.fixture
def server(challenge: Path):
    """A running server on the challenge (stopped after the test)."""
    running = Server(challenge).start()
    yield running
    running.kill()
