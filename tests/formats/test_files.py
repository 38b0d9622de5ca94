"""Files: npz and pb round trips, ground truth in both formats, conversion, unreadable files."""

import json

import numpy as np
import pytest

from benchmark.errors import BenchmarkError, InvalidInputError
from benchmark.formats import (
    GroundTruth,
    UnreadableFileError,
    convert,
    ground_truth_from_arrays,
    load_ground_truth,
    load_submission,
    save_ground_truth,
    save_submission,
    shifts_pb2,
    validate_submission,
)
from synthetic_submissions import synthetic_arrays


@pytest.fixture
def case():
    sub, gt = synthetic_arrays(40, 3, seed=5)
    sub["is_ood"] = gt["is_ood"].copy()
    sub["metadata"] = np.array(json.dumps({"team": "t", "method": "m"}))
    return sub, gt


def _same_submission(a, b):
    assert a.scene_id.tolist() == b.scene_id.tolist()  # string width may differ
    for name in ("track_id", "trajectories", "weights", "uncertainty", "mode_mask", "is_ood"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name


def test_npz_pb_npz_round_trip_is_identical(tmp_path, case):
    np.savez(tmp_path / "a.npz", **case[0])
    original = load_submission(tmp_path / "a.npz")
    save_submission(original, tmp_path / "a.pb")
    via_pb = load_submission(tmp_path / "a.pb")
    save_submission(via_pb, tmp_path / "b.npz")
    back = load_submission(tmp_path / "b.npz")
    _same_submission(original, via_pb)
    _same_submission(original, back)
    assert back.trajectories.dtype == np.float32
    assert original.metadata == {"team": "t", "method": "m"} and via_pb.metadata == {}


def test_pb_is_readable_by_the_generated_classes(tmp_path, case):
    sub = validate_submission(case[0]).raise_if_invalid()
    save_submission(sub, tmp_path / "a.pb")
    message = shifts_pb2.Submission.FromString((tmp_path / "a.pb").read_bytes())
    op = message.predictions[7]
    assert (op.scene_id, op.track_id) == (sub.scene_id[7], sub.track_id[7])
    assert op.uncertainty_measure == sub.uncertainty[7] and op.is_ood == sub.is_ood[7]
    assert [w.weight for w in op.weighted_trajectories] == sub.weights[7].tolist()
    points = op.weighted_trajectories[2].trajectory.points
    assert [(p.x, p.y, p.z) for p in points] == [(x, y, 0.0) for x, y in sub.trajectories[7, 2].tolist()]


def test_variable_mode_counts_through_pb(tmp_path):
    message = shifts_pb2.Submission()
    for i, k in enumerate([1, 3, 2]):
        op = message.predictions.add(track_id=i, scene_id="s", uncertainty_measure=float(i))
        for m in range(k):
            wt = op.weighted_trajectories.add(weight=1.0 / k if m < k - 1 else 1.0 - (k - 1) / k)
            wt.trajectory.points.extend(shifts_pb2.Vector3(x=m, y=t) for t in range(25))
    (tmp_path / "v.pb").write_bytes(message.SerializeToString())
    sub = load_submission(tmp_path / "v.pb")
    assert sub.num_modes == 3 and sub.modes_per_request.tolist() == [1, 3, 2]
    assert sub.mode_mask.tolist() == [[True, False, False], [True, True, True], [True, True, False]]
    assert sub.weights[0].tolist() == [1.0, 0.0, 0.0]
    save_submission(sub, tmp_path / "v.npz")
    again = load_submission(tmp_path / "v.npz")
    _same_submission(sub, again)
    save_submission(again, tmp_path / "v2.pb")
    assert (tmp_path / "v2.pb").read_bytes() == message.SerializeToString()


def test_pb_trajectory_with_wrong_point_count(tmp_path):
    message = shifts_pb2.Submission()
    op = message.predictions.add(track_id=1, scene_id="s", uncertainty_measure=1.0)
    op.weighted_trajectories.add(weight=1.0).trajectory.points.extend(shifts_pb2.Vector3(x=1) for _ in range(30))
    (tmp_path / "t.pb").write_bytes(message.SerializeToString())
    with pytest.raises(InvalidInputError, match=r"trajectory of mode 0 must have 25 points \(5 s at 5 Hz\); got 30 \[scene 's', track 1\]"):
        load_submission(tmp_path / "t.pb")


def test_pb_omitted_uncertainty_reads_as_zero_and_warns(tmp_path, case):
    sub = validate_submission(case[0]).raise_if_invalid()
    message = shifts_pb2.Submission.FromString(_pb_bytes(tmp_path, sub))
    for op in message.predictions:
        op.ClearField("uncertainty_measure")
    (tmp_path / "u.pb").write_bytes(message.SerializeToString())
    report = validate_submission(tmp_path / "u.pb")
    assert report.ok and [w.kind for w in report.warnings] == ["constant_uncertainty"]
    assert not report.submission.uncertainty.any()


def _pb_bytes(tmp_path, sub):
    save_submission(sub, tmp_path / "tmp.pb")
    return (tmp_path / "tmp.pb").read_bytes()


class TestGroundTruth:
    def test_npz_and_pb_round_trips(self, tmp_path, case):
        arrays = dict(case[1], tag_track=np.array(["Moscow"] * 40), tag_kMoveLeft=np.arange(40) % 3 == 0)
        gt = ground_truth_from_arrays(arrays)
        save_ground_truth(gt, tmp_path / "gt.npz")
        save_ground_truth(gt, tmp_path / "gt.pb")
        from_npz, from_pb = load_ground_truth(tmp_path / "gt.npz"), load_ground_truth(tmp_path / "gt.pb")
        for other in (from_npz, from_pb):
            assert np.array_equal(other.trajectory, gt.trajectory) and other.trajectory.dtype == np.float64
            assert np.array_equal(other.is_ood, gt.is_ood) and other.scene_id.tolist() == gt.scene_id.tolist()
        assert sorted(from_npz.tags) == ["kMoveLeft", "track"] and from_npz.tags["kMoveLeft"].dtype == bool
        assert from_pb.tags == {}

    def test_pb_follows_the_shifts_convention(self, tmp_path, case):
        save_ground_truth(ground_truth_from_arrays(case[1]), tmp_path / "gt.pb")
        op = shifts_pb2.Submission.FromString((tmp_path / "gt.pb").read_bytes()).predictions[3]
        assert len(op.weighted_trajectories) == 1 and op.weighted_trajectories[0].weight == 1.0
        assert op.is_ood == case[1]["is_ood"][3]

    def test_a_submission_is_not_ground_truth(self, tmp_path, case):
        save_submission(validate_submission(case[0]).raise_if_invalid(), tmp_path / "s.pb")
        with pytest.raises(InvalidInputError, match=r"exactly one trajectory per request; got 3 \(is this a submission\?\)") as caught:
            load_ground_truth(tmp_path / "s.pb")
        assert caught.value.counts() == {"gt_modes": 40}

    @pytest.mark.parametrize(
        "change, match",
        [
            (lambda a: a.update(trajectory=a["trajectory"][:, :20]), r"trajectory must have shape \(N, 25, 2\); got \(40, 20, 2\)"),
            (lambda a: a["trajectory"].__setitem__((2, 3, 0), np.nan), r"trajectory must be finite; got 1 NaN/inf value\(s\) \[scene 'scene_0', track 3\]"),
            (lambda a: a.pop("is_ood"), "is_ood is missing from ground truth"),
            (lambda a: a.update(is_ood=a["is_ood"].astype(int)), "is_ood must have dtype bool; got int64"),
            (lambda a: a["track_id"].__setitem__(1, a["track_id"][0]), "request appears 2 times"),
            (lambda a: a.update(tag_track=np.zeros(40)), r"tag_track must have a unicode dtype \(scene tags\) or bool"),
        ],
        ids=["horizon", "nan", "no-ood", "ood-int", "duplicate", "tag-float"],
    )
    def test_bad_ground_truth(self, tmp_path, case, change, match):
        arrays = {k: v.copy() for k, v in case[1].items()}
        change(arrays)
        np.savez(tmp_path / "gt.npz", **arrays)
        with pytest.raises(InvalidInputError, match=match):
            load_ground_truth(tmp_path / "gt.npz")

    def test_saving_invalid_ground_truth_writes_nothing(self, tmp_path, case):
        gt = ground_truth_from_arrays(case[1])
        broken = GroundTruth(gt.scene_id, gt.track_id, np.full_like(gt.trajectory, np.nan), gt.is_ood)
        with pytest.raises(InvalidInputError, match="trajectory must be finite"):
            save_ground_truth(broken, tmp_path / "gt.npz")
        assert list(tmp_path.iterdir()) == []


class TestConvert:
    def test_submission_both_ways(self, tmp_path, case):
        np.savez(tmp_path / "a.npz", **case[0])
        report = convert(tmp_path / "a.npz", tmp_path / "a.pb")
        assert (report.kind, report.n, report.dropped) == ("submission", 40, ("metadata",))
        assert convert(tmp_path / "a.pb", tmp_path / "b.npz").kind == "submission"
        _same_submission(load_submission(tmp_path / "a.npz"), load_submission(tmp_path / "b.npz"))

    def test_ground_truth_both_ways(self, tmp_path, case):
        np.savez(tmp_path / "gt.npz", **case[1])
        assert convert(tmp_path / "gt.npz", tmp_path / "gt.pb").kind == "ground_truth"
        assert convert(tmp_path / "gt.pb", tmp_path / "gt2.npz").kind == "ground_truth"
        a, b = load_ground_truth(tmp_path / "gt.npz"), load_ground_truth(tmp_path / "gt2.npz")
        assert np.array_equal(a.trajectory, b.trajectory) and np.array_equal(a.is_ood, b.is_ood)

    def test_invalid_input_is_not_converted(self, tmp_path, case):
        case[0]["weights"][0] *= 2
        np.savez(tmp_path / "a.npz", **case[0])
        with pytest.raises(InvalidInputError, match="weights must sum to 1"):
            convert(tmp_path / "a.npz", tmp_path / "a.pb")
        assert not (tmp_path / "a.pb").exists()

    def test_unknown_suffix(self, tmp_path, case):
        np.savez(tmp_path / "a.npz", **case[0])
        with pytest.raises(BenchmarkError, match=r"file type of .*a.csv must be .npz or .pb; got '.csv'"):
            convert(tmp_path / "a.npz", tmp_path / "a.csv")


class TestUnreadable:
    @pytest.fixture
    def files(self, tmp_path, case):
        np.savez(tmp_path / "a.npz", **case[0])
        save_submission(validate_submission(case[0]).raise_if_invalid(), tmp_path / "a.pb")
        return tmp_path

    @pytest.mark.parametrize("suffix", [".npz", ".pb"])
    def test_truncated_file_is_one_line_naming_it(self, files, suffix):
        data = (files / f"a{suffix}").read_bytes()
        (files / f"cut{suffix}").write_bytes(data[: len(data) // 2])
        with pytest.raises(UnreadableFileError) as caught:
            load_submission(files / f"cut{suffix}")
        message = str(caught.value)
        assert "\n" not in message and f"cut{suffix}" in message and "truncated" in message
        assert caught.value.counts() == {"unreadable": 1}

    def test_truncated_npz_member(self, files):
        # cut inside the last member but keep a central directory: a corrupt archive
        import zipfile

        with zipfile.ZipFile(files / "a.npz") as src, zipfile.ZipFile(files / "bad.npz", "w") as dst:
            for info in src.infolist():
                data = src.read(info)
                dst.writestr(info.filename, data[: len(data) // 3] if info.filename == "trajectories.npy" else data)
        with pytest.raises(UnreadableFileError, match=r"cannot read submission .*bad.npz: truncated or corrupt .npz archive"):
            load_submission(files / "bad.npz")

    def test_missing_file_and_directory(self, files):
        with pytest.raises(UnreadableFileError, match=r"cannot read submission .*nope.npz: no such file"):
            load_submission(files / "nope.npz")
        (files / "dir.pb").mkdir()
        with pytest.raises(UnreadableFileError, match="it is a directory"):
            load_submission(files / "dir.pb")

    def test_text_file_named_npz_or_pb(self, files):
        (files / "x.npz").write_text("hello")
        (files / "x.pb").write_bytes(b"\xff\xff\xff")
        with pytest.raises(UnreadableFileError, match="not an .npz archive"):
            load_submission(files / "x.npz")
        with pytest.raises(UnreadableFileError, match="truncated or not a Shifts Submission protobuf"):
            load_submission(files / "x.pb")
