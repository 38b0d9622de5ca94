"""Every command that writes a file or a folder, used as a stranger uses it.

Each output is given as a path relative to another working directory, with spaces and non-ASCII
letters, with an upper-case suffix, as an existing folder (or an existing file where a folder is
wanted), inside a read-only folder, under a missing folder, with stdout closed before the command
prints, and with Ctrl-C a second after the start. Every case ends in exit 0 with the output whole, or
in exit 2 or 130 with one line on stderr and nothing partial left; never a traceback.

The cases that need their own process (no privileges, a closed pipe, a signal) run the command as a
subprocess; the others call the ``bench`` entry point in this process.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from benchmark.cli import main
from benchmark.formats import load_ground_truth, load_submission
from synthetic_submissions import synthetic_arrays

ROOT = Path(__file__).resolve().parents[2]
NON_ASCII = "dossier é ü/résultat ü"


@dataclass(frozen=True)
class Inputs:
    sub: Path
    gt: Path
    subs: Path
    tiny: Path
    scene: str


@dataclass(frozen=True)
class Writer:
    """A command and the output it writes: ``args(inputs, output, case folder)`` is its command line."""

    name: str
    args: Callable[[Inputs, str, Path], list[str]]
    suffix: str  # "" for a folder
    whole: Callable[[Path], None]  # raises unless the output is whole
    needs: tuple[str, ...] = ()  # modules of optional extras


def _npz_submission(path: Path) -> None:
    assert load_submission(path).n == 60


def _json_result(path: Path) -> None:
    assert json.loads(path.read_text(encoding="utf-8"))["subsets"]["full"]["n"] == 60


def _csv_rows(n: int | None) -> Callable[[Path], None]:
    def check(path: Path) -> None:
        lines = path.read_text(encoding="utf-8").splitlines()
        assert len(lines) > 1 and (n is None or len(lines) == n + 1)
    return check


def _ground_truth(path: Path) -> None:
    assert load_ground_truth(path).n > 0


def _png(path: Path) -> None:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _board(path: Path) -> None:
    assert {"leaderboard.csv", "leaderboard.json", "leaderboard.md"} <= {p.name for p in path.iterdir()}
    assert len(json.loads((path / "leaderboard.json").read_text(encoding="utf-8"))["tables"]["full"]["rows"]) == 2


def _report(path: Path) -> None:
    assert "</html>" in (path / "index.html").read_text(encoding="utf-8")


def _public_copy(path: Path) -> None:
    assert any(path.rglob("*.pb"))


def _generated(path: Path) -> None:
    assert json.loads((path / "manifest.json").read_text(encoding="utf-8"))["preset"]["name"] == "tiny"


FAST = ["--resamples", "5"]
WRITERS = [
    Writer("convert", lambda i, o, d: ["convert", i.sub, o], ".npz", _npz_submission),
    Writer("evaluate --json", lambda i, o, d: ["evaluate", i.sub, "-g", i.gt, *FAST, "--json", o], ".json",
           _json_result),
    Writer("evaluate --per-request", lambda i, o, d: ["evaluate", i.sub, "-g", i.gt, *FAST, "--per-request", o],
           ".csv", _csv_rows(60)),
    Writer("data ground-truth", lambda i, o, d: ["data", "ground-truth", i.tiny, "--out", o], ".npz", _ground_truth),
    Writer("data render", lambda i, o, d: ["data", "render", i.tiny, "--scene", i.scene, "--out", o], ".png", _png,
           ("cv2",)),
    Writer("data stats", lambda i, o, d: ["data", "stats", i.tiny, "--csv", o], ".csv", _csv_rows(None)),
    Writer("run-baseline", lambda i, o, d: ["run-baseline", "constant_velocity", "--data", i.tiny, "--out", o,
                                            "--runs-dir", d / "runs"], ".npz", lambda p: load_submission(p),
           ("torch",)),
    Writer("leaderboard", lambda i, o, d: ["leaderboard", i.subs, "-g", i.gt, *FAST, "--no-cache", "--out", o], "",
           _board),
    Writer("report", lambda i, o, d: ["report", i.subs, "-g", i.gt, *FAST, "--no-cache", "--out", o], "", _report,
           ("matplotlib",)),
    Writer("challenge prepare", lambda i, o, d: ["challenge", "prepare", i.tiny, "--out", o, "--ground-truth",
                                                 d / "private.npz", "--seed", "1"], "", _public_copy),
    Writer("data generate", lambda i, o, d: ["data", "generate", "--preset", "tiny", "--workers", "2", "--no-progress",
                                             "--out", o], "", _generated, ("sumo",)),
]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, tiny_root: Path) -> Inputs:
    d = tmp_path_factory.mktemp("inputs")
    sub, gt = synthetic_arrays(60, 3, seed=2)
    np.savez(d / "sub.npz", **sub, metadata=np.array(json.dumps({"team": "stranger"})))
    np.savez(d / "gt.npz", **gt)
    (d / "subs").mkdir()
    shutil.copy(d / "sub.npz", d / "subs" / "a.npz")
    np.savez(d / "subs" / "b.npz", **dict(sub, trajectories=sub["trajectories"] + np.float32(1)))
    scene = next((tiny_root / "evaluation_pb").rglob("*.pb")).stem
    return Inputs(d / "sub.npz", d / "gt.npz", d / "subs", tiny_root, scene)


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return env


def _in_process(args: list[str], cwd: Path, capsys, monkeypatch) -> tuple[int, str]:
    """(exit code, stderr) of the entry point run here, in ``cwd``."""
    monkeypatch.chdir(cwd)
    monkeypatch.setattr(sys, "argv", ["bench", *map(str, args)])
    code = 0
    try:
        main()
    except SystemExit as done:
        code = done.code or 0
    return code, capsys.readouterr().err


def _unprivileged() -> list[str]:
    """A prefix that runs a command without the right to write where its user may not: as root, without
    the capabilities that pass over file permissions (a root that may not is refused as any user is)."""
    if os.geteuid() != 0:
        return []
    if shutil.which("setpriv") is None:
        pytest.skip("running as root without setpriv to drop the right to write anywhere")
    return ["setpriv", "--inh-caps=-all", "--bounding-set=-dac_override,-dac_read_search,-fowner"]


def _subprocess(args: list[str], cwd: Path, *, prefix: tuple[str, ...] = (), closed_stdout: bool = False,
                interrupt_after_s: float | None = None) -> tuple[int, str]:
    """(exit code, stderr) of the command in its own process: stdout closed before it starts writing, or
    SIGINT after ``interrupt_after_s``."""
    proc = subprocess.Popen([*prefix, sys.executable, "-m", "benchmark", *map(str, args)], cwd=cwd, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if closed_stdout:
        proc.stdout.close()
    if interrupt_after_s is not None:
        _wait_for_the_command(proc)
        time.sleep(interrupt_after_s)
        proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=300)
    except ValueError:  # stdout closed: read stderr alone
        err = proc.stderr.read()
        proc.wait(timeout=300)
    return proc.returncode, err


def _wait_for_the_command(proc: subprocess.Popen, timeout_s: float = 120) -> None:
    """Wait until the command runs (NumPy is loaded, as every command loads it after the CLI has started)
    or has ended: on a loaded machine the interpreter alone can take a second to start, and Ctrl-C while
    Python starts up is Python's to report."""
    maps = Path(f"/proc/{proc.pid}/maps")
    deadline = time.monotonic() + timeout_s
    while proc.poll() is None and time.monotonic() < deadline:
        try:
            if "_multiarray_umath" in maps.read_text():
                return
        except OSError:  # no /proc: count the second from the start
            return
        time.sleep(0.05)


def _leftovers(folder: Path) -> list[str]:
    """What a failed or interrupted command left in ``folder`` (hidden temporary files included)."""
    return sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []


CASES = ["relative", "non-ascii", "upper-case", "existing-other", "read-only", "missing-parent", "stdout-closed",
         "sigint"]


def _arrange(case: str, suffix: str, base: Path) -> tuple[Path, Path, str]:
    """(working folder, output, the output as given on the command line) of a case, its folders made."""
    out = base / f"out{suffix}"
    if case == "relative":
        cwd = base / "elsewhere"
        (cwd / "into here").mkdir(parents=True)
        out = cwd / "into here" / f"dossier é{suffix}"
        return cwd, out, os.path.relpath(out, cwd)
    if case == "non-ascii":
        out = base / f"{NON_ASCII}{suffix}"
        out.parent.mkdir(parents=True)
    elif case == "upper-case":
        out = base / f"OUT{suffix.upper()}"
    elif case == "existing-other":  # a folder where a file is wanted, a file where a folder is
        if suffix:
            out.mkdir()
            (out / "keep").write_text("keep me")
        else:
            out.write_text("keep me")
    elif case == "read-only":
        (base / "locked").mkdir()
        out = base / "locked" / f"out{suffix}"
    elif case == "missing-parent":
        out = base / "no such folder" / f"out{suffix}"
    return base, out, str(out)


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("writer", WRITERS, ids=[w.name.replace(" ", "-") for w in WRITERS])
def test_a_stranger_gets_the_whole_output_or_one_line(writer, case, inputs, tmp_path, capsys, monkeypatch):
    for module in writer.needs:
        pytest.importorskip(module)
    folder_output = writer.suffix == ""
    if case == "upper-case" and folder_output:
        pytest.skip("a folder has no suffix")
    if writer.name == "data generate" and case in ("non-ascii", "upper-case", "stdout-closed"):
        pytest.skip("a generation takes half a minute: the relative case makes one (spaces and non-ASCII "
                    "included), test_stdout_closed_on_a_finished_generation the other")
    base = tmp_path / "case"
    base.mkdir()
    cwd, out, given = _arrange(case, writer.suffix, base)
    expect_ok = case in ("relative", "non-ascii", "upper-case", "stdout-closed", "sigint")
    locked = base / "locked"

    args = writer.args(inputs, given, base)
    if case == "read-only":
        locked.chmod(0o555)
        try:
            code, err = _subprocess(args, cwd, prefix=tuple(_unprivileged()))
        finally:
            locked.chmod(0o755)
    elif case == "stdout-closed":
        code, err = _subprocess(args, cwd, closed_stdout=True)
    elif case == "sigint":
        code, err = _subprocess(args, cwd, interrupt_after_s=1.0)
    else:
        code, err = _in_process(args, cwd, capsys, monkeypatch)

    assert "Traceback" not in err, err
    if code == 0 and expect_ok:
        writer.whole(out)
        return
    if case == "sigint" and code in (130, -signal.SIGINT):
        _whole_or_nothing(writer, out, code, err)
        return
    assert not expect_ok, (code, err)
    assert len(err.strip().splitlines()) == 1 and err.startswith("error: "), err  # a warning would be a 2nd line
    assert code == 2, (code, err)
    if case == "existing-other":
        assert (out.read_text() if folder_output else sorted(p.name for p in out.iterdir())) == (
            "keep me" if folder_output else ["keep"])
    elif case == "read-only":
        assert str(locked) in err and _leftovers(locked) == []
    elif case == "missing-parent":
        assert "no such folder" in err and not out.parent.exists()


def _whole_or_nothing(writer: Writer, out: Path, code: int, err: str) -> None:
    """After Ctrl-C: at most the line "interrupted" (with how to resume), and the output whole or not there.

    When Ctrl-C comes as the interpreter exits, Python ends itself by the signal (-SIGINT): then the line
    may be missing, or the command's exit code.
    """
    line = err.strip()
    said = line == "interrupted" or (line.startswith("interrupted; run the same command again") and "\n" not in line)
    assert said or (code != 130 and line == ""), err
    if writer.suffix == "":  # a generation keeps what it simulated in a hidden .staging for the rerun
        if [n for n in _leftovers(out) if not n.startswith(".")]:
            writer.whole(out)
    elif out.exists():
        writer.whole(out)
    assert [n for n in _leftovers(out.parent) if n.startswith(f".{out.stem}.")] == []  # no temporary file


def test_stdout_closed_on_a_finished_generation(tiny_root: Path, tmp_path: Path):
    code, err = _subprocess(["data", "generate", "--preset", "tiny", "--no-progress", "--out", tiny_root], tmp_path,
                            closed_stdout=True)
    assert (code, err) == (0, "")


PLAIN_SCRIPT = """\
import sys
from benchmark.data import open_split
from benchmark.evaluate import evaluate
from benchmark.world import ensure_benchmark

root = ensure_benchmark("tiny", root=sys.argv[1], progress=False)
print("requests", open_split(root, "dev").n)
print("scored", evaluate(sys.argv[2], sys.argv[3], n_resamples=10).subsets["full"].n)
"""


def test_the_readme_entry_points_run_from_a_plain_script(tiny_root: Path, inputs: Inputs, tmp_path: Path):
    """``ensure_benchmark``, ``open_split`` and ``evaluate`` from a script without a ``__main__`` block."""
    script = tmp_path / "plain.py"
    script.write_text(PLAIN_SCRIPT)
    run = subprocess.run([sys.executable, str(script), str(tiny_root), str(inputs.sub), str(inputs.gt)],
                         cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "scored 60" in run.stdout and int(run.stdout.split("requests ")[1].split()[0]) > 0


def test_a_plain_script_that_generates_is_told_to_add_a_main_block(tmp_path: Path):
    """The workers import the script again: it stops them and says so, within seconds, leaving no folder."""
    pytest.importorskip("sumo")
    script = tmp_path / "plain.py"
    script.write_text(PLAIN_SCRIPT)
    root = tmp_path / "new"
    run = subprocess.run([sys.executable, str(script), str(root), "-", "-"], cwd=tmp_path, env=_env(),
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1 and 'if __name__ == "__main__":' in run.stderr.splitlines()[-1]
    assert not root.exists()
