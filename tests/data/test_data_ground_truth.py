import math

import numpy as np
import pytest

from benchmark.data import ground_truth_for, write_dataset_split
from benchmark.errors import InvalidInputError
from data_scenes import blank_scene, moving_vehicle


def _scenes():
    a = blank_scene("a", track=1)  # Moscow: eval_in
    moving_vehicle(a, 3, 5.0, 1.0, 4.0, -3.0)
    moving_vehicle(a, 8, -7.0, 2.0, -1.0, 0.5, yaw=0.2)  # reversing: velocity against the nose
    a.prediction_requests.add(track_id=3, trajectory_tags=[0, 4])
    a.prediction_requests.add(track_id=8, trajectory_tags=[3])
    b = blank_scene("b", track=6, precipitation=2)  # TelAviv rain: eval_shifted
    moving_vehicle(b, 1, 0.0, 0.0, 0.0, 6.0)
    b.prediction_requests.add(track_id=1, trajectory_tags=[9])
    c = blank_scene("c", track=2)  # Skolkovo: not in eval
    moving_vehicle(c, 1, 0.0, 0.0, 1.0, 0.0)
    c.prediction_requests.add(track_id=1)
    return [a, b, c]


def _expected(scene, track_id):
    """The future in the agent frame, one point at a time from the protobuf scene."""
    now = next(t for t in scene.past_vehicle_tracks[-1].tracks if t.track_id == track_id)
    yaw = now.yaw
    if now.linear_velocity.x * math.cos(yaw) + now.linear_velocity.y * math.sin(yaw) < 0:
        yaw += math.pi
    out = []
    for step in scene.future_vehicle_tracks:
        t = next(t for t in step.tracks if t.track_id == track_id)
        dx, dy = t.position.x - now.position.x, t.position.y - now.position.y
        out.append((dx * math.cos(yaw) + dy * math.sin(yaw), -dx * math.sin(yaw) + dy * math.cos(yaw)))
    return np.array(out)


def test_ground_truth_of_the_eval_split(tmp_path):
    scenes = _scenes()
    write_dataset_split(tmp_path, "evaluation", scenes)
    gt = ground_truth_for(tmp_path, "eval", workers=1)
    assert gt.scene_id.tolist() == ["a", "a", "b"] and gt.track_id.tolist() == [3, 8, 1]
    assert gt.track_id.dtype == np.int64 and gt.trajectory.dtype == np.float64 and gt.trajectory.shape == (3, 25, 2)
    for i, (scene, track) in enumerate([(scenes[0], 3), (scenes[0], 8), (scenes[1], 1)]):
        np.testing.assert_allclose(gt.trajectory[i], _expected(scene, track), atol=1e-9)
    assert gt.is_ood.tolist() == [False, False, True]
    assert gt.tags["track"].tolist() == ["Moscow", "Moscow", "TelAviv"]
    assert gt.tags["precipitation"].tolist() == ["kNoPrecipitation", "kNoPrecipitation", "kRain"]
    assert gt.tags["kMoveLeft"].tolist() == [True, False, False]
    assert gt.tags["kStationary"].tolist() == [False, False, True]
    assert gt.tags["kMoveBack"].dtype == bool and len(gt.tags) == 5 + 10
    assert gt.metadata["split"] == "eval"


def test_a_split_without_futures_has_no_ground_truth(tmp_path):
    public = blank_scene("public", track=1, with_future=False)
    moving_vehicle(public, 1, 0.0, 0.0, 1.0, 0.0, steps=range(25))
    public.prediction_requests.add(track_id=1)
    write_dataset_split(tmp_path, "evaluation", [_scenes()[0], public])
    with pytest.raises(InvalidInputError, match=r"no_future: .*0000001\.pb: scene has no future steps"):
        ground_truth_for(tmp_path, "eval_in", workers=1)
    gt = ground_truth_for(tmp_path, "eval_in", skip_invalid=True, workers=1)
    assert gt.scene_id.tolist() == ["a", "a"] and gt.metadata["skipped"] == {"no_future": 1}
