"""What the readers refuse before reading: npz headers, .pb sizes and counts (benchmark.formats.limits)."""

from __future__ import annotations

import io
import json
import tracemalloc
import zipfile

import numpy as np
import pytest

from benchmark.errors import InvalidInputError
from benchmark.formats import (
    UnreadableFileError,
    convert,
    ground_truth_from_arrays,
    load_ground_truth,
    load_submission,
    save_submission,
    shifts_pb2,
    validate_submission,
)
from benchmark.formats.limits import MAX_PB_BYTES, max_pb_bytes
from benchmark.formats.pb import DecodeLimits, decode_predictions
from synthetic_submissions import synthetic_arrays
from _wire import length_delimited as _field, varint as _varint

N, K = 8, 3


@pytest.fixture
def case():
    sub, gt = synthetic_arrays(N, K, seed=4)
    return sub, ground_truth_from_arrays(gt), gt


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _header(descr, shape, data: bytes = b"") -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array_header_2_0(buffer, {"descr": descr, "fortran_order": False, "shape": shape})
    return buffer.getvalue() + data


def _archive(path, arrays, **members: bytes):
    """An .npz of ``arrays`` with some members replaced by raw ``.npy`` bytes (deflated)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, value in arrays.items():
            if name not in members:
                archive.writestr(f"{name}.npy", _npy(value))
        for name, data in members.items():
            archive.writestr(f"{name}.npy", data)
    return path


class TestNpzHeaders:
    def test_more_requests_than_the_ground_truth_allows_is_refused_unread(self, tmp_path, case):
        sub, gt, _ = case
        path = _archive(tmp_path / "s.npz", sub, trajectories=_header("<f4", (400_000, 25, 25, 2)))
        with pytest.raises(InvalidInputError) as caught:
            load_submission(path, ground_truth=gt)
        assert caught.value.counts() == {"size": 1}  # not also missing, nor a shape mismatch with N = 8
        assert str(caught.value.problems[0]) == (
            f"size: trajectories declares N = 400000 requests (shape (400000, 25, 25, 2)) in {path}; "
            f"at most {2 * N} are read (2 x the ground truth's {N} requests)"
        )

    def test_up_to_twice_the_ground_truth_is_read_so_that_each_extra_request_is_named(self, tmp_path, case):
        sub, gt, _ = case
        doubled = {name: np.concatenate([value, value]) for name, value in sub.items()}
        np.savez(tmp_path / "d.npz", **doubled)
        with pytest.raises(InvalidInputError) as caught:
            load_submission(tmp_path / "d.npz", ground_truth=gt)
        assert caught.value.counts() == {"duplicate_key": N}

    def test_without_ground_truth_the_caps_are_absolute(self, tmp_path, case):
        sub, _, _ = case
        path = _archive(tmp_path / "s.npz", sub, trajectories=_header("<f4", (5_000_000, 25, 25, 2)),
                        track_id=_header("<i8", (20_000_000,)))
        with pytest.raises(InvalidInputError) as caught:
            load_submission(path)
        messages = [p.message for p in caught.value.problems]
        assert messages == [
            f"trajectories declares 25 GB of data (shape (5000000, 25, 25, 2), float32) in {path}; at most "
            "8.59 GB is read per array (MAX_MEMBER_BYTES in benchmark/formats/limits.py)",
            f"track_id declares N = 20000000 requests (shape (20000000,)) in {path}; at most 10000000 are read "
            "(MAX_REQUESTS in benchmark/formats/limits.py)",
        ]

    @pytest.mark.parametrize(
        "member, header, kind, match",
        [
            ("trajectories", ("<f4", (N, K, 30, 2)), "horizon",
             r"trajectories must have shape \(N, K, 25, 2\); got \(8, 3, 30, 2\) in .* \(T = 30 steps"),
            ("trajectories", ("<f4", (N, 26, 25, 2)), "too_many_modes",
             r"trajectories declares K = 26 modes \(shape \(8, 26, 25, 2\)\) in .*; at most 25 are allowed"),
            ("weights", ("<f4", (N, -3)), "shape", r"weights must have shape \(N, K\); got \(8, -3\)"),
            ("uncertainty", ("<f4", (N, 1)), "shape", r"uncertainty must have shape \(N,\); got \(8, 1\)"),
            ("scene_id", ("<U100000", (N,)), "size",
             r"scene_id must have at most 256 characters per string; got <U100000 in "),
            ("track_id", ("<c16", (N,)), "dtype", r"track_id must have an integer dtype \(int64\); got complex128"),
            ("weights", ("|V8", (N, K)), "dtype", r"weights must have dtype float32; got \|V8"),
            ("metadata", ("<U8", (2,)), "shape", r"metadata must have shape \(\); got \(2,\)"),
        ],
        ids=["T-30", "K-26", "negative", "rank", "long-ids", "complex", "void", "metadata-1d"],
    )
    def test_impossible_headers(self, tmp_path, case, member, header, kind, match):
        sub, gt, _ = case
        path = _archive(tmp_path / "s.npz", sub, **{member: _header(*header)})
        with pytest.raises(InvalidInputError, match=match) as caught:
            load_submission(path, ground_truth=gt)
        assert caught.value.counts() == {kind: 1}

    def test_every_header_problem_in_one_pass_with_the_content_of_the_others(self, tmp_path, case):
        sub, gt, _ = case
        sub = dict(sub, uncertainty=sub["uncertainty"].copy())
        sub["uncertainty"][2] = np.nan
        path = _archive(tmp_path / "s.npz", sub, trajectories=_header("<f4", (N, K, 30, 2)),
                        weights=_header("|O", (N, K)), extra=_header("<f4", (10**9,)))
        with pytest.raises(InvalidInputError) as caught:
            load_submission(path, ground_truth=gt)
        assert caught.value.counts() == {"horizon": 1, "dtype": 1, "unknown_array": 1, "nonfinite": 1}

    def test_data_shorter_than_its_header_is_unreadable_in_one_line(self, tmp_path, case):
        sub, gt, _ = case
        path = _archive(tmp_path / "s.npz", sub, weights=_header("<f4", (N, K), b"\0" * 10))
        with pytest.raises(UnreadableFileError, match=r"truncated or corrupt .npz archive \('weights.npy' holds "):
            load_submission(path, ground_truth=gt)

    def test_data_beyond_what_the_header_declares_is_not_read(self, tmp_path, case):
        sub, gt, _ = case
        data = _npy(sub["weights"]) + b"\xff" * 100_000
        sub_read = load_submission(_archive(tmp_path / "s.npz", sub, weights=data), ground_truth=gt)
        assert np.array_equal(sub_read.weights, sub["weights"])

    def test_a_header_length_of_4_gb_is_not_read(self, tmp_path, case):
        sub, gt, _ = case
        lying = b"\x93NUMPY\x02\x00" + (2**32 - 1).to_bytes(4, "little") + bytes(20_000_000)  # deflates to 20 kB
        path = _archive(tmp_path / "s.npz", sub, weights=lying)
        tracemalloc.start()
        try:
            with pytest.raises(UnreadableFileError, match=r"member 'weights.npy' is not an .npy array \(EOF"):
                load_submission(path, ground_truth=gt)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < 5_000_000

    def test_a_member_that_is_not_npy_and_a_member_twice(self, tmp_path, case):
        sub, gt, _ = case
        with pytest.raises(UnreadableFileError, match=r"member 'weights.npy' is not an .npy array \(the magic string"):
            load_submission(_archive(tmp_path / "s.npz", sub, weights=b"plain text"), ground_truth=gt)
        np.savez(tmp_path / "t.npz", **sub)
        with zipfile.ZipFile(tmp_path / "t.npz", "a") as archive:
            archive.writestr("weights", _npy(sub["weights"]))
        with pytest.raises(UnreadableFileError, match="the archive holds array 'weights' twice"):
            load_submission(tmp_path / "t.npz", ground_truth=gt)

    def test_ground_truth_headers(self, tmp_path, case):
        _, _, arrays = case
        path = _archive(tmp_path / "g.npz", arrays, trajectory=_header("<f8", (N, 25, 3)),
                        tag_track=_header("<U1000", (N,)))
        with pytest.raises(InvalidInputError) as caught:
            load_ground_truth(path)
        assert caught.value.counts() == {"shape": 1, "size": 1}

    def test_convert_checks_headers_too(self, tmp_path, case):
        sub, _, _ = case
        path = _archive(tmp_path / "s.npz", sub, trajectories=_header("<f4", (N, 40, 25, 2)))
        with pytest.raises(InvalidInputError, match="trajectories declares K = 40 modes"):
            convert(path, tmp_path / "s.pb")
        assert not (tmp_path / "s.pb").exists()


class TestEmpty:
    def test_zero_requests_is_a_problem_not_a_crash(self, tmp_path, case):
        sub, gt, arrays = case
        np.savez(tmp_path / "z.npz", **{name: value[:0] for name, value in sub.items()})
        with pytest.raises(InvalidInputError) as caught:
            load_submission(tmp_path / "z.npz", ground_truth=gt)
        assert caught.value.counts() == {"empty": 1, "missing_key": N}
        assert validate_submission(tmp_path / "z.npz").counts() == {"empty": 1}
        np.savez(tmp_path / "gz.npz", **{name: value[:0] for name, value in arrays.items()})
        with pytest.raises(InvalidInputError, match=r"ground truth .*gz.npz has no requests") as caught:
            load_ground_truth(tmp_path / "gz.npz")
        assert caught.value.counts() == {"empty": 1}

    def test_zero_modes_with_a_mode_mask(self, case):
        sub, _, _ = case
        arrays = dict(sub, trajectories=sub["trajectories"][:, :0], weights=sub["weights"][:, :0],
                      mode_mask=np.zeros((N, 0), dtype=bool))
        assert validate_submission(arrays).counts() == {"no_modes": N, "weight_sum": N}


class TestContent:
    def test_ground_truth_coordinates_the_scorer_cannot_square(self, case):
        _, _, arrays = case
        arrays = dict(arrays, trajectory=arrays["trajectory"].copy())
        arrays["trajectory"][3, 4, 0] = 1e300
        match = r"range: trajectory must be within 1e\+06 m of the agent; got 1e\+300 \[scene 'scene_0', track 4\]"
        with pytest.raises(InvalidInputError, match=match):
            ground_truth_from_arrays(arrays)

    def test_metadata_nested_too_deeply(self, case):
        sub, _, _ = case
        report = validate_submission(dict(sub, metadata=np.array("[" * 5000 + "]" * 5000)))
        assert report.counts() == {"metadata": 1}
        assert "nested too deeply" in report.errors[0].message




class TestPb:
    @pytest.fixture
    def pb_bytes(self, tmp_path, case):
        save_submission(validate_submission(case[0]).raise_if_invalid(), tmp_path / "a.pb")
        return (tmp_path / "a.pb").read_bytes()

    def test_a_file_larger_than_the_cap_is_refused_before_parsing(self, tmp_path, case, pb_bytes):
        _, gt, _ = case
        path = tmp_path / "big.pb"
        path.write_bytes(pb_bytes + b"\0" * (max_pb_bytes(N) - len(pb_bytes) + 1))
        with pytest.raises(UnreadableFileError, match=(
            rf"cannot read submission .*big.pb: the file is 524289 bytes \(524 kB\); at most 524288 are read "
            r"\(MAX_PB_BYTES_PER_REQUEST per request it may hold in benchmark/formats/limits.py\)"
        )):
            load_submission(path, ground_truth=gt)
        with open(tmp_path / "sparse.pb", "wb") as handle:
            handle.truncate(MAX_PB_BYTES + 1)  # sparse: nothing is written, nothing is read
        match = rf"the file is {MAX_PB_BYTES + 1} bytes \(8.59 GB\); at most {MAX_PB_BYTES} are read \(MAX_PB_BYTES in"
        with pytest.raises(UnreadableFileError, match=match):
            load_submission(tmp_path / "sparse.pb")

    def test_more_requests_than_allowed(self, tmp_path, case):
        _, gt, _ = case
        (tmp_path / "many.pb").write_bytes(b"\x0a\x00" * (2 * N + 1))
        with pytest.raises(UnreadableFileError, match=(
            rf"it holds more than {2 * N} requests \(top-level fields\): over the limit of 2 x the ground truth's {N} requests"
        )):
            load_submission(tmp_path / "many.pb", ground_truth=gt)

    def test_too_many_modes_are_counted_not_decoded(self, tmp_path, case, pb_bytes):
        _, gt, _ = case
        message = shifts_pb2.Submission.FromString(pb_bytes)
        modes = message.predictions[5].weighted_trajectories
        for _ in range(40 - K):
            modes.add().CopyFrom(modes[0])
        (tmp_path / "m.pb").write_bytes(message.SerializeToString())
        with pytest.raises(InvalidInputError) as caught:
            load_submission(tmp_path / "m.pb", ground_truth=gt)
        assert caught.value.counts() == {"too_many_modes": 1}  # its 40 weights sum to more than 1: not checked
        assert caught.value.problems[0].message.startswith("request has 40 modes; at most 25 are allowed")
        assert caught.value.problems[0].key == (str(gt.scene_id[5]), int(gt.track_id[5]))

    def test_a_message_of_too_many_fields_and_a_long_scene_id(self, tmp_path, case, pb_bytes):
        _, gt, _ = case
        (tmp_path / "f.pb").write_bytes(_field(1, b"\x08\x01" + b"\x1a\x00" * 1000) + pb_bytes)
        match = r"it holds a message of more than 1000 fields \(at byte 3\): over the limit of MAX_PB_MESSAGE_FIELDS"
        with pytest.raises(UnreadableFileError, match=match):
            load_submission(tmp_path / "f.pb", ground_truth=gt)
        (tmp_path / "s.pb").write_bytes(_field(1, _field(2, b"s" * 1025)) + pb_bytes)
        match = r"it holds a scene_id of 1025 bytes \(request 0\), more than 1024: over the limit of 4 x MAX_ID_CHARS"
        with pytest.raises(UnreadableFileError, match=match):
            load_submission(tmp_path / "s.pb", ground_truth=gt)

    def test_decoding_tiny_fields_holds_a_bounded_amount_whatever_the_size(self):
        # 12 MB of empty points (2 bytes each): scanned in one pass, their field tables would take 900 MB
        mode = _field(3, _field(1, b"\x0a\x00" * 999))
        data = _field(1, b"\x08\x01" + mode * 25) * 240
        tracemalloc.start()
        try:
            decoded = decode_predictions(data, limits=DecodeLimits(max_modes=25, max_message_fields=1000))
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert decoded.point_counts.tolist() == [[999] * 25] * 240
        assert peak < 450_000_000

    def test_a_ground_truth_with_many_modes_says_it_may_be_a_submission(self, tmp_path, case, pb_bytes):
        message = shifts_pb2.Submission.FromString(pb_bytes)
        modes = message.predictions[0].weighted_trajectories
        for _ in range(30 - K):
            modes.add().CopyFrom(modes[0])
        (tmp_path / "g.pb").write_bytes(message.SerializeToString())
        with pytest.raises(InvalidInputError, match=r"exactly one trajectory per request; got 30 \(is this a submission\?\)"):
            load_ground_truth(tmp_path / "g.pb")


def test_metadata_json_round_trip_is_untouched(tmp_path, case):
    sub, gt, _ = case
    np.savez(tmp_path / "s.npz", **dict(sub, metadata=np.array(json.dumps({"team": "t"}))))
    assert load_submission(tmp_path / "s.npz", ground_truth=gt).metadata == {"team": "t"}
