"""``bench evaluate`` on hostile and broken files, as a user runs it: exit 2, one line per problem, no
output written, and a cost in line with the file's size, not with what its headers declare."""

from __future__ import annotations

import io
import json
import re
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from benchmark.formats import save_submission, shifts_pb2, validate_submission
from synthetic_submissions import synthetic_arrays

N, K = 60, 4
HOSTILE_SHAPE = (400_000, 25, 25, 2)  # float32: 2.0 GB of zeros, about 1.9 MB deflated
MAX_RSS_MB = 400  # the command itself (Python, NumPy, pandas) takes about 150 MB
# runs the bench command and, on exit, writes its peak resident memory in kB (VmHWM, that of this
# process since exec: getrusage's ru_maxrss would also count the pytest process it was forked from)
PEAK_WRAPPER = """
import atexit, re, runpy, sys
report = sys.argv.pop(1)
def write_peak():
    with open("/proc/self/status") as status, open(report, "w") as out:
        out.write(re.search(r"VmHWM:\\s*(\\d+)", status.read()).group(1))
atexit.register(write_peak)
sys.argv[0] = "bench"
runpy.run_module("benchmark", run_name="__main__")
"""


def _zip(members: list[tuple[str, bytes, int, int]]) -> bytes:
    """A zip archive of deflated members ``(name, raw deflate stream, uncompressed size, CRC-32)``."""
    local, central = io.BytesIO(), io.BytesIO()
    for name, stream, size, crc in members:
        offset = local.tell()
        fields = (20, 0, 8, 0, 0x21, crc, len(stream), size, len(name.encode()), 0)  # version, flags, deflate, time, date
        local.write(struct.pack("<IHHHHHIIIHH", 0x04034B50, *fields) + name.encode() + stream)
        central.write(struct.pack("<IH", 0x02014B50, 20) + struct.pack("<HHHHHIIIHH", *fields)
                      + struct.pack("<HHHII", 0, 0, 0, 0, offset) + name.encode())
    directory = central.getvalue()
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(members), len(members), len(directory), local.tell(), 0)
    return local.getvalue() + directory + end


def _deflated(data: bytes) -> tuple[bytes, int, int]:
    packer = zlib.compressobj(9, zlib.DEFLATED, -15)
    return packer.compress(data) + packer.flush(), len(data), zlib.crc32(data)


def _deflated_zeros(head: bytes, n_zeros: int) -> tuple[bytes, int, int]:
    """``head`` then ``n_zeros`` zero bytes, deflated without compressing them all.

    After a sync flush, deflating another chunk of zeros after zeros gives the same bytes every time,
    so one compressed chunk is repeated; only the CRC-32 runs over every byte.
    """
    chunk = 1 << 24
    zeros = bytes(chunk)
    packer = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = packer.compress(head + zeros) + packer.flush(zlib.Z_SYNC_FLUSH)
    block = packer.compress(zeros) + packer.flush(zlib.Z_SYNC_FLUSH)
    repeats, rest = divmod(n_zeros - 2 * chunk, chunk)
    tail = packer.compress(bytes(rest)) + packer.flush()
    crc = zlib.crc32(head)
    for _ in range(repeats + 2):
        crc = zlib.crc32(zeros, crc)
    return first + block * (repeats + 1) + tail, len(head) + n_zeros, zlib.crc32(bytes(rest), crc)


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


@pytest.fixture
def files(tmp_path):
    sub, gt = synthetic_arrays(N, K, seed=2)
    np.savez(tmp_path / "gt.npz", **gt)
    return tmp_path, sub


def _hostile_npz(path: Path, sub: dict[str, np.ndarray]) -> None:
    """A valid submission but for ``trajectories``, whose header declares HOSTILE_SHAPE (all zeros)."""
    head = io.BytesIO()
    np.lib.format.write_array_header_2_0(head, {"descr": "<f4", "fortran_order": False, "shape": HOSTILE_SHAPE})
    members = [(f"{name}.npy", *_deflated(_npy(value))) for name, value in sub.items() if name != "trajectories"]
    members.append(("trajectories.npy", *_deflated_zeros(head.getvalue(), int(np.prod(HOSTILE_SHAPE)) * 4)))
    path.write_bytes(_zip(members))


def _evaluate(d: Path, submission: Path, peak: Path | None = None) -> tuple[int, str]:
    """Run ``python -m benchmark evaluate`` in a child (writing its peak memory to ``peak`` when given);
    returns its exit code and output (stdout and stderr)."""
    start = [sys.executable, "-c", PEAK_WRAPPER, str(peak)] if peak else [sys.executable, "-m", "benchmark"]
    command = [*start, "evaluate", str(submission), "--ground-truth", str(d / "gt.npz"), "--json", str(d / "out.json"),
               "--per-request", str(d / "per.csv"), "--resamples", "0"]
    run = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, errors="replace")
    return run.returncode, run.stdout


def _assert_refused(d: Path, code: int, output: str, submission: Path) -> list[str]:
    assert code == 2, output
    assert output.startswith("error: ") and str(submission) in output and "Traceback" not in output, output
    assert not (d / "out.json").exists() and not (d / "per.csv").exists()
    assert sorted(p.name for p in d.iterdir()) == sorted(["gt.npz", submission.name])  # no temporary files left
    return output.splitlines()


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the peak memory from /proc")
def test_a_huge_declared_shape_is_refused_from_its_header(files, tmp_path_factory):
    d, sub = files
    _hostile_npz(d / "hostile.npz", sub)
    assert (d / "hostile.npz").stat().st_size < 3_000_000
    peak = tmp_path_factory.mktemp("peak") / "kB"
    code, output = _evaluate(d, d / "hostile.npz", peak)
    lines = _assert_refused(d, code, output, d / "hostile.npz")
    assert lines[0].endswith("1 problem(s) (size: 1)")
    assert lines[1] == (
        f"  size: trajectories declares N = 400000 requests (shape {HOSTILE_SHAPE}) in {d / 'hostile.npz'}; "
        f"at most {2 * N} are read (2 x the ground truth's {N} requests)"
    )
    assert int(peak.read_text()) // 1024 < MAX_RSS_MB


def _zero_requests(d, sub):
    np.savez(d / "bad.npz", **{name: value[:0] for name, value in sub.items()})
    return d / "bad.npz", r"empty: .*bad.npz has no requests"


def _object_array(d, sub):
    np.savez(d / "bad.npz", **dict(sub, scene_id=sub["scene_id"].astype(object)))
    return d / "bad.npz", r"dtype: scene_id must not be an object array \(dtype=object\)"


def _too_many_modes_header(d, sub):
    np.savez(d / "bad.npz", **dict(sub, trajectories=np.zeros((N, 26, 25, 2), np.float32),
                                   weights=np.full((N, 26), 1 / 26, np.float32)))
    return d / "bad.npz", r"too_many_modes: trajectories declares K = 26 modes .*\n.*too_many_modes: weights declares K = 26"


def _truncated_npz(d, sub):
    np.savez(d / "whole.npz", **sub)
    (d / "bad.npz").write_bytes((d / "whole.npz").read_bytes()[:5000])
    (d / "whole.npz").unlink()
    return d / "bad.npz", r"^error: cannot read submission .*bad.npz: not an .npz archive"


def _garbage_pb(d, sub):
    (d / "bad.pb").write_bytes(bytes(range(256)) * 4)
    return d / "bad.pb", r"^error: cannot read submission .*bad.pb: truncated or not a Shifts Submission protobuf"


def _another_message_pb(d, sub):
    point = shifts_pb2.Vector3(x=1.5, y=2.5, z=3.5)
    (d / "bad.pb").write_bytes(point.SerializeToString() * 10)
    return d / "bad.pb", r"^error: cannot read submission .*bad.pb: truncated or not a Shifts Submission protobuf"


def _thirty_modes_pb(d, sub):
    save_submission(validate_submission(sub).raise_if_invalid(), d / "bad.pb")
    message = shifts_pb2.Submission.FromString((d / "bad.pb").read_bytes())
    extra = message.predictions[4].weighted_trajectories
    for _ in range(26):
        extra.add().CopyFrom(extra[0])
    (d / "bad.pb").write_bytes(message.SerializeToString())
    return d / "bad.pb", r"1 problem\(s\) \(too_many_modes: 1\)\n  too_many_modes: request has 30 modes; at most 25"


@pytest.mark.parametrize(
    "make",
    [_zero_requests, _object_array, _too_many_modes_header, _truncated_npz, _garbage_pb, _another_message_pb,
     _thirty_modes_pb],
    ids=["zero-requests", "object-array", "K-26", "truncated-npz", "garbage-pb", "vector3-pb", "30-modes-pb"],
)
def test_broken_files_exit_2_with_one_line_per_problem_and_write_nothing(files, make):
    d, sub = files
    path, match = make(d, sub)
    code, output = _evaluate(d, path)
    _assert_refused(d, code, output, path)
    assert re.search(match, output, re.MULTILINE), output


def test_a_valid_file_still_scores(files):
    d, sub = files
    np.savez(d / "sub.npz", **sub)
    code, output = _evaluate(d, d / "sub.npz")
    assert code == 0, output
    assert json.loads((d / "out.json").read_text())["subsets"]["full"]["n"] == N
