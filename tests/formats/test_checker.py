"""The submission checker: every kind of bad input, all problems in one pass, nothing fixed silently."""

import re

import numpy as np
import pytest

from benchmark.errors import InvalidInputError
from benchmark.formats import ground_truth_from_arrays, load_submission, validate_submission
from synthetic_submissions import synthetic_arrays

N, K = 20, 5


@pytest.fixture
def arrays():
    sub, _ = synthetic_arrays(N, K, seed=3)
    return {name: value.copy() for name, value in sub.items()}


@pytest.fixture
def gt():
    _, truth = synthetic_arrays(N, K, seed=3)
    return ground_truth_from_arrays(truth)


def key(arrays, i):
    return (str(arrays["scene_id"][i]), int(arrays["track_id"][i]))


def errors(arrays, **kwargs):
    report = validate_submission(arrays, **kwargs)
    assert report.submission is None
    return report


def test_valid_arrays_give_a_frozen_submission(arrays, gt):
    report = validate_submission(arrays, gt)
    assert report.ok and report.summary() == f"ok: {N} requests, {K} modes"
    sub = report.submission
    assert sub.n == N and sub.num_modes == K and sub.mode_mask.all()
    with pytest.raises(ValueError):
        sub.weights[0, 0] = 1.0  # read-only: validated once, trusted after


@pytest.mark.parametrize(
    "name, shape, kind, match",
    [
        ("trajectories", (N, K, 30, 2), "horizon", r"trajectories must have shape \(N, K, 25, 2\); got \(20, 5, 30, 2\) in <arrays>"),
        ("trajectories", (N, K, 25, 3), "shape", r"trajectories must have shape \(N, K, 25, 2\) with N = 20; got \(20, 5, 25, 3\)"),
        ("weights", (N, K + 1), "shape", r"weights must have shape \(N, K\) = \(20, 5\); got \(20, 6\)"),
        ("uncertainty", (N - 1,), "shape", r"uncertainty must have shape \(N,\) = \(20,\); got \(19,\)"),
    ],
    ids=["horizon-30", "three-coords", "weights-K", "uncertainty-N"],
)
def test_wrong_shapes(arrays, name, shape, kind, match):
    arrays[name] = np.zeros(shape, dtype=arrays[name].dtype)
    report = errors(arrays)
    assert report.counts()[kind] == 1
    with pytest.raises(InvalidInputError, match=match):
        report.raise_if_invalid()


@pytest.mark.parametrize(
    "name, dtype, match",
    [
        ("trajectories", np.float64, "trajectories must have dtype float32; got float64"),
        ("weights", np.float16, "weights must have dtype float32; got float16"),
        ("uncertainty", np.int32, "uncertainty must have dtype float32; got int32"),
        ("track_id", np.float64, r"track_id must have an integer dtype \(int64\); got float64"),
        ("scene_id", bytes, r"scene_id must have a unicode string dtype \(e.g. <U16\); got \|S\d+"),
    ],
)
def test_wrong_dtypes_say_expected_and_found(arrays, name, dtype, match):
    arrays[name] = arrays[name].astype(dtype)
    with pytest.raises(InvalidInputError, match=match):
        errors(arrays).raise_if_invalid()


@pytest.mark.parametrize("name, index", [("trajectories", (4, 1, 7, 0)), ("weights", (5, 2)), ("uncertainty", (6,))])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_values_name_array_and_request(arrays, name, index, value):
    arrays[name][index] = value
    report = errors(arrays)
    problem = next(p for p in report.errors if p.kind == "nonfinite")
    assert problem.key == key(arrays, index[0])
    assert re.search(rf"{name} must be finite; got 1 NaN/inf value\(s\)", problem.message)


def test_negative_weight(arrays):
    arrays["weights"][2] = [0.5, 0.6, -0.1, 0.0, 0.0]
    report = errors(arrays)
    assert report.counts() == {"negative_weight": 1}
    assert report.errors[0].key == key(arrays, 2)
    assert report.errors[0].message == "weights must be >= 0; got -0.10000000149011612 at mode 2"


def test_every_bad_weight_sum_is_listed_with_its_sum(arrays):
    arrays["weights"][[1, 9, 13]] *= np.float32(0.95)
    report = errors(arrays)
    assert report.counts() == {"weight_sum": 3}
    assert [p.key for p in report.errors] == [key(arrays, i) for i in (1, 9, 13)]
    assert all(re.fullmatch(r"weights must sum to 1 \(\|sum - 1\| <= 1e-8 \+ 1e-5\); got 0\.9[45]\d+", p.message) for p in report.errors)


def test_weight_sum_tolerance_is_numpy_isclose_default(arrays):
    arrays["weights"][:] = 0.0
    arrays["weights"][:, 0] = 1.0
    arrays["weights"][0, 0] = np.float32(1 + 9e-6)  # |sum - 1| <= 1e-8 + 1e-5: accepted
    arrays["weights"][1, 0] = np.float32(1 + 1.2e-5)  # beyond: rejected
    report = errors(arrays)
    assert [p.key for p in report.errors] == [key(arrays, 1)]


def test_more_than_25_modes_is_rejected_with_the_reason(arrays):
    arrays["trajectories"] = np.repeat(arrays["trajectories"][:, :1], 26, axis=1)
    arrays["weights"] = np.full((N, 26), 1 / 26, dtype=np.float32)
    with pytest.raises(InvalidInputError, match="has K = 26 modes; at most 25 are allowed .*silently keep the 25 largest weights"):
        validate_submission(arrays).raise_if_invalid()


def test_duplicate_keys_are_each_listed(arrays):
    arrays["scene_id"][3], arrays["track_id"][3] = key(arrays, 2)
    report = errors(arrays)
    assert report.counts() == {"duplicate_key": 1}
    assert report.errors[0].key == key(arrays, 2) and report.errors[0].message == "request appears 2 times"


def test_keys_missing_from_and_not_in_ground_truth(arrays, gt):
    expected_missing = key(arrays, 0)
    arrays["track_id"][0] = 999
    report = errors(arrays, ground_truth=gt)
    assert report.counts() == {"unknown_key": 1, "missing_key": 1}
    unknown, missing = report.errors
    assert unknown.key == (expected_missing[0], 999) and "is not in the ground truth" in unknown.message
    assert missing.key == expected_missing and missing.message == "request of the ground truth is missing from the submission"


def test_fewer_requests_than_ground_truth(arrays, gt):
    short = {name: value[:-3] for name, value in arrays.items()}
    report = errors(short, ground_truth=gt)
    assert report.counts() == {"missing_key": 3}


@pytest.mark.parametrize(
    "change, kind, match",
    [
        (lambda a: a.pop("uncertainty"), "missing_array", "uncertainty is missing from <arrays>"),
        (lambda a: a.update(weight=a["weights"]), "unknown_array", "unknown array 'weight' in <arrays>"),
        (lambda a: a["scene_id"].__setitem__(0, ""), "empty_scene_id", "scene_id must be a non-empty string"),
        (lambda a: a["track_id"].__setitem__(0, -4), "track_id", "track_id must be >= 0; got -4"),
        (lambda a: a.update(metadata=np.array("{not json")), "metadata", "metadata must hold a JSON object; got invalid JSON"),
        (lambda a: a.update(metadata=np.array("[1, 2]")), "metadata", "metadata must hold a JSON object; got list"),
        (lambda a: a.update(is_ood=np.zeros(N, dtype=np.int8)), "dtype", "is_ood must have dtype bool; got int8"),
    ],
    ids=["missing", "unknown", "empty-scene", "negative-track", "bad-json", "json-list", "is-ood-int"],
)
def test_other_problems(arrays, change, kind, match):
    change(arrays)
    report = errors(arrays)
    assert kind in report.counts()
    with pytest.raises(InvalidInputError, match=match):
        report.raise_if_invalid()


def test_all_problems_in_one_pass_with_counts(arrays, gt):
    arrays["trajectories"][1, 0, 0, 0] = np.nan
    arrays["trajectories"][2, 3, 5, 1] = np.inf
    arrays["weights"][4] *= 2
    arrays["weights"][6] *= 2
    arrays["weights"][7, 0] = -arrays["weights"][7, 0]
    arrays["uncertainty"][8] = np.nan
    arrays["track_id"][10] = 12345
    arrays["extra"] = np.zeros(3)
    with pytest.raises(InvalidInputError) as caught:
        validate_submission(arrays, gt).raise_if_invalid()
    assert caught.value.counts() == {
        "unknown_array": 1,
        "unknown_key": 1,
        "missing_key": 1,
        "nonfinite": 3,
        "negative_weight": 1,
        "weight_sum": 3,
    }
    text = str(caught.value)
    assert text.startswith("<arrays>: 10 problem(s) (unknown_array: 1, unknown_key: 1, missing_key: 1, nonfinite: 3,")
    assert len(text.splitlines()) == 11  # header + one line per problem


def test_constant_uncertainty_is_a_warning_not_an_error(arrays):
    arrays["uncertainty"][:] = 0.0
    report = validate_submission(arrays)
    assert report.ok
    (warning,) = report.warnings
    assert warning.kind == "constant_uncertainty"
    assert "uncertainty is 0.0 for all 20 requests" in warning.message and "R-AUC will equal its random baseline" in warning.message


class TestModeMask:
    def test_variable_mode_counts(self, arrays):
        mask = np.ones((N, K), dtype=bool)
        mask[0, 2:] = False
        arrays["weights"][0] = [0.5, 0.5, 0, 0, 0]
        arrays["mode_mask"] = mask
        arrays["trajectories"][0, 4] = 123.0  # ignored: stored as zeros
        sub = validate_submission(arrays).raise_if_invalid()
        assert sub.modes_per_request.tolist() == [2] + [K] * (N - 1)
        assert not sub.trajectories[0, 2:].any()
        assert arrays["trajectories"][0, 4].max() == 123.0  # the caller's array is untouched

    def test_weight_on_padded_mode_and_request_without_modes(self, arrays):
        mask = np.ones((N, K), dtype=bool)
        mask[0, 4] = False
        mask[1] = False
        arrays["mode_mask"] = mask
        report = errors(arrays)
        # row 0: weight on its padded mode, so its real modes sum to less than 1; row 1: no real mode
        assert report.counts() == {"no_modes": 1, "padded_weight": 2, "weight_sum": 2}
        assert [p.key for p in report.errors if p.kind == "no_modes"] == [key(arrays, 1)]


class TestNormalizeWeights:
    def test_logits_are_rejected_unless_asked(self, arrays):
        arrays["weights"] = np.random.default_rng(0).normal(size=(N, K)).astype(np.float32)
        assert not validate_submission(arrays).ok
        sub = validate_submission(arrays, normalize_weights="softmax").raise_if_invalid()
        expected = np.exp(arrays["weights"].astype(np.float64))
        expected /= expected.sum(axis=1, keepdims=True)
        np.testing.assert_allclose(sub.weights, expected, rtol=1e-6)
        assert sub.weight_normalization == "softmax"

    def test_sum_normalisation(self, arrays):
        arrays["weights"] = arrays["weights"] * np.float32(3.0)
        sub = validate_submission(arrays, normalize_weights="sum").raise_if_invalid()
        np.testing.assert_allclose(sub.weights.sum(axis=1), 1.0, rtol=1e-6)
        assert sub.weight_normalization == "sum"

    def test_sum_normalisation_still_rejects_negative_and_zero(self, arrays):
        arrays["weights"][0] = [1, -1, 0, 0, 0]
        arrays["weights"][1] = 0
        report = validate_submission(arrays, normalize_weights="sum")
        assert report.counts() == {"negative_weight": 1, "weight_sum": 2}

    def test_unknown_rule(self, arrays):
        with pytest.raises(InvalidInputError, match="normalize_weights must be"):
            validate_submission(arrays, normalize_weights="max")


def test_object_array_is_rejected_never_unpickled(tmp_path, arrays):
    path = tmp_path / "obj.npz"
    arrays["scene_id"] = arrays["scene_id"].astype(object)
    np.savez(path, **arrays)
    with pytest.raises(InvalidInputError, match=r"scene_id must not be an object array \(dtype=object\) in .*obj.npz") as caught:
        load_submission(path)
    assert caught.value.counts() == {"dtype": 1}  # not also reported missing


def test_softmax_of_a_non_finite_row_reports_it_without_numpy_warnings(arrays, recwarn):
    arrays["weights"][0, 1] = np.nan
    report = validate_submission(arrays, normalize_weights="softmax")
    assert report.counts() == {"nonfinite": 1}
    assert not [w for w in recwarn.list if issubclass(w.category, RuntimeWarning)]


def test_checking_a_submission_again_keeps_its_weight_rule(arrays):
    arrays["weights"] = arrays["weights"] * np.float32(2)
    sub = validate_submission(arrays, normalize_weights="sum").raise_if_invalid()
    assert validate_submission(sub).raise_if_invalid().weight_normalization == "sum"
