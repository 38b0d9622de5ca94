"""The vectorised protobuf reader and writer against the generated classes (upb)."""

import numpy as np
import pytest

from benchmark.formats import shifts_pb2 as pb
from benchmark.formats.pb import decode_predictions, encode_predictions
from benchmark.formats.wire import WireError
from _wire import varint as _varint


def _random_case(seed, n=60, k=4):
    rng = np.random.default_rng(seed)
    traj = rng.normal(size=(n, k, 25, 2)).astype(np.float32)
    traj[rng.random(traj.shape) < 0.15] = 0.0
    traj[rng.random(traj.shape) < 0.05] = -0.0
    traj[0, 0] = 0.0  # a mode whose every point is the origin: empty Vector3 messages
    weights = rng.random((n, k)).astype(np.float32)
    weights[rng.random(weights.shape) < 0.2] = 0.0
    u = rng.normal(size=n).astype(np.float32)
    u[::7] = 0.0
    ood = rng.random(n) < 0.5
    mask = rng.random((n, k)) < 0.8
    mask[:, 0] = True
    mask[3] = False  # a request without modes
    track = rng.integers(0, 2**64 - 1, size=n, dtype=np.uint64)
    track[::5] = 0
    scene = np.array(["" if i % 11 == 0 else f"scène-{i}-" + "x" * (i % 150) for i in range(n)])
    return scene, track, traj, weights, u, ood, mask


def _message(scene, track, traj, weights, u, ood, mask):
    msg = pb.Submission()
    for i in range(len(track)):
        op = msg.predictions.add(
            track_id=int(track[i]), scene_id=str(scene[i]), uncertainty_measure=float(u[i]), is_ood=bool(ood[i])
        )
        for k in np.flatnonzero(mask[i]):
            wt = op.weighted_trajectories.add(weight=float(weights[i, k]))
            wt.trajectory.points.extend(pb.Vector3(x=float(x), y=float(y)) for x, y in traj[i, k])
    return msg


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_encoding_is_byte_identical_to_serialize_to_string(seed):
    case = _random_case(seed)
    mine = b"".join(bytes(chunk) for chunk in encode_predictions(*case))
    assert mine == _message(*case).SerializeToString()


@pytest.mark.parametrize("seed", [0, 1])
def test_decoding_matches_the_generated_classes(seed):
    scene, track, traj, weights, u, ood, mask = _random_case(seed)
    data = _message(scene, track, traj, weights, u, ood, mask).SerializeToString()
    got = decode_predictions(data)
    assert got.scene_id.tolist() == scene.tolist()
    assert np.array_equal(got.track_id, track)
    assert np.array_equal(got.uncertainty, u) and np.array_equal(got.is_ood, ood)
    assert np.array_equal(got.mode_mask.sum(axis=1), mask.sum(axis=1))
    for i in range(len(track)):
        modes = np.flatnonzero(mask[i])
        assert np.array_equal(got.trajectories[i, : modes.size], traj[i, modes])
        assert np.array_equal(got.weights[i, : modes.size], weights[i, modes])
        assert not got.trajectories[i, modes.size :].any()
    assert np.all(got.point_counts[got.mode_mask] == 25)



def test_decoding_follows_protobuf_merge_rules():
    # fields out of order, a repeated scalar (last wins), an unknown field, z set, and one
    # ObjectPrediction split in two serialized pieces (merged: modes appended, scalars last wins)
    first = pb.ObjectPrediction(track_id=5, scene_id="a", uncertainty_measure=1.0)
    wt = first.weighted_trajectories.add(weight=1.0)
    wt.trajectory.points.extend(pb.Vector3(x=i, y=-i, z=7.0) for i in range(25))
    second = pb.ObjectPrediction(track_id=6, uncertainty_measure=2.5)
    second.weighted_trajectories.add(weight=0.0).trajectory.points.extend(pb.Vector3(x=1, y=2) for _ in range(25))
    unknown = bytes([6 << 3, 0x01])  # field 6, varint 1: not in the schema
    body = second.SerializeToString() + unknown + first.SerializeToString()
    data = b"\x0a" + _varint(len(body)) + body
    reference = pb.Submission.FromString(data)
    got = decode_predictions(data)
    op = reference.predictions[0]
    assert got.track_id.tolist() == [op.track_id] == [5]
    assert got.scene_id.tolist() == [op.scene_id] == ["a"]
    assert got.uncertainty.tolist() == [op.uncertainty_measure] == [1.0]
    assert got.mode_mask.sum() == len(op.weighted_trajectories) == 2
    assert got.trajectories[0, 0, :, 0].tolist() == [1.0] * 25
    assert got.trajectories[0, 1, :, 1].tolist() == [-float(i) for i in range(25)]


def test_trajectories_with_wrong_point_counts_are_reported_not_fatal():
    op = pb.ObjectPrediction(track_id=1, scene_id="s")
    op.weighted_trajectories.add(weight=1.0).trajectory.points.extend(pb.Vector3(x=1, y=1) for _ in range(30))
    got = decode_predictions(pb.Submission(predictions=[op]).SerializeToString())
    assert got.point_counts.tolist() == [[30]]
    assert got.trajectories.shape == (1, 1, 25, 2)


@pytest.mark.parametrize(
    "data, match",
    [
        (b"\x0a\x05\x08", "declares 5 bytes but only 1 remain"),
        (b"\x0a\x02\x08\x80", "truncated varint"),
        (b"\x08\x01", "field 1 at byte 0 must have wire type 2"),
        (b"\x0a\x01\x0b", "unsupported wire type 3"),
        (b"\x0a\x02\x12\x05", "runs past the end of its message"),
    ],
    ids=["short-file", "cut-varint", "not-a-submission", "group", "bad-length"],
)
def test_malformed_bytes_raise_wire_error(data, match):
    with pytest.raises(WireError, match=match):
        decode_predictions(data)


def test_empty_message_is_zero_requests():
    got = decode_predictions(b"")
    assert got.trajectories.shape == (0, 0, 25, 2)
