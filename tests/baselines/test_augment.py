"""Raster augmentation: a rotated or mirrored batch is the batch of a rotated frame or a mirrored world."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from baselines.augment import AugmentConfig, augment_batch, augment_raster, draw_transforms
from benchmark.data import RasterConfig, SceneRenderer, channel_names, scene_to_arrays
from benchmark.data.requests import extract_request, valid_request_mask
from synthetic_scenes import random_scene
from benchmark.errors import BenchmarkError

CHANNEL = {name: k for k, name in enumerate(channel_names(RasterConfig()))}
VECTOR_PAIRS = [("vehicle_velocity_x", "vehicle_velocity_y"), ("vehicle_acceleration_x", "vehicle_acceleration_y"),
                ("pedestrian_velocity_x", "pedestrian_velocity_y")]


def _frame_transform(angle: float, mirror: bool) -> torch.Tensor:
    """T = S R(-angle), written out."""
    c, s = math.cos(angle), math.sin(angle)
    t = np.array([[c, s], [-s, c]])
    if mirror:
        t[1] *= -1
    return torch.from_numpy(t)[None]


def _scene_and_request(seed: int):
    scene = random_scene(np.random.default_rng(seed), f"scene-{seed}", n_vehicles=20, n_pedestrians=6, n_lanes=60)
    arrays = scene_to_arrays(scene)
    track = int(arrays.request_track_ids[valid_request_mask(arrays)][0])
    return scene, arrays, extract_request(arrays, track)


def _mirror_world(message) -> None:
    """Mirror a scene protobuf about the global x-axis in place: every point's y, every velocity's and
    acceleration's y and every yaw change sign; sizes (``dimensions``) stay."""
    for field, value in message.ListFields():
        if field.name == "dimensions":
            continue
        if field.type == field.TYPE_MESSAGE:
            children = [value] if hasattr(value, "DESCRIPTOR") else value  # one message or a repeated field
            for child in children:
                names = {f.name for f in child.DESCRIPTOR.fields}
                if {"x", "y"} <= names:
                    child.y = -child.y
                else:
                    _mirror_world(child)
        elif field.name == "yaw":
            setattr(message, "yaw", -value)


@pytest.mark.parametrize("seed", [0, 1])
def test_rotation_equals_the_raster_of_the_rotated_frame_and_turns_the_future(seed):
    _, arrays, request = _scene_and_request(seed)
    renderer = SceneRenderer(arrays)
    angle = math.radians(8.0)
    base = renderer.render(request.state)
    redrawn = renderer.render(dataclasses.replace(request.state, heading=request.state.heading + angle))
    out = augment_raster(torch.from_numpy(base)[None], _frame_transform(angle, False))[0].numpy()

    other_way = augment_raster(torch.from_numpy(base)[None], _frame_transform(-angle, False))[0].numpy()
    for name in ("road_polygons", "lane_occupancy", "vehicle_occupancy"):
        k = CHANNEL[name]
        agree = np.mean((out[k] > 0) == (redrawn[k] > 0))  # resampled, not redrawn: edges differ
        wrong = np.mean((other_way[k] > 0) == (redrawn[k] > 0))
        assert agree > 0.9 and 1 - agree < 0.6 * (1 - wrong), (name, agree, wrong)
    both = (out[0] > 0) & (redrawn[0] > 0)
    assert both.sum() > 20
    # agent-frame vectors turned like the frame, where both have a vehicle; each raster's vectors are
    # float32 multiples of the spacing near the frame's translation (2**-9 m/s at 2e4 m), as the official ones
    for x, y in VECTOR_PAIRS[:2]:
        assert np.allclose(out[CHANNEL[x]][both], redrawn[CHANNEL[x]][both], atol=4e-3)
        assert np.allclose(out[CHANNEL[y]][both], redrawn[CHANNEL[y]][both], atol=4e-3)
    yaw = CHANNEL["vehicle_yaw"]
    assert np.allclose(out[yaw][both], redrawn[yaw][both])  # the global yaw does not turn with the view
    direction, occupancy = CHANNEL["lane_direction"], CHANNEL["lane_occupancy"]

    def direction_gap(a, b):  # median angle between two rasters' lane directions where both have a lane
        lanes = (a[occupancy] > 0) & (b[occupancy] > 0)
        return np.median(np.abs(np.angle(np.exp(1j * (a[direction] - b[direction]))))[lanes])

    # short random lanes quantise the pixel angles; the turned angles are still far closer than the wrong turn
    assert direction_gap(out, redrawn) < 0.3 * direction_gap(other_way, redrawn)
    assert np.all(out[direction][out[occupancy] == 0] == 0)

    # the rotated frame's future is the future turned by -angle
    batch = {"ground_truth": torch.from_numpy(request.ground_truth[None].astype(np.float32)),
             "history": torch.from_numpy(request.history[None].astype(np.float32)),
             "velocity": torch.from_numpy(request.velocity[None].astype(np.float32)),
             "acceleration": torch.from_numpy(request.acceleration[None].astype(np.float32)),
             "scene_id": [request.scene_id], "track_id": [request.track_id]}
    t = _frame_transform(angle, False)[0].numpy()
    for key in ("ground_truth", "history", "velocity", "acceleration"):
        moved = torch.einsum("bij,b...j->b...i", _frame_transform(angle, False).float(), batch[key])
        assert np.allclose(moved.numpy()[0], np.asarray(batch[key][0]) @ t.T, atol=1e-5)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mirror_equals_the_raster_and_request_of_the_mirrored_world(seed):
    scene, arrays, request = _scene_and_request(seed)
    mirrored_scene = type(scene)()
    mirrored_scene.CopyFrom(scene)
    _mirror_world(mirrored_scene)
    m_arrays = scene_to_arrays(mirrored_scene)
    m_request = extract_request(m_arrays, request.track_id)

    base = SceneRenderer(arrays).render(request.state)
    expected = SceneRenderer(m_arrays).render(m_request.state)
    out = augment_raster(torch.from_numpy(base)[None], _frame_transform(0.0, True))[0].numpy()
    for name, k in CHANNEL.items():
        agree = np.mean(np.isclose(out[k], expected[k], atol=1e-4))
        assert agree > 0.995, (name, agree)  # pixel rounding and line drawing are not exactly symmetric

    config = AugmentConfig(mirror=True)
    # find a salt whose draw mirrors this request, then the whole batch must be the mirrored world's
    salt = next(s for s in range(64)
                if torch.linalg.det(draw_transforms(config, [request.scene_id], [request.track_id], (s,)))[0] < 0)
    batch = {"raster": torch.from_numpy(base)[None],
             **{key: torch.from_numpy(getattr(request, key)[None].astype(np.float32))
                for key in ("ground_truth", "history", "velocity", "acceleration")},
             "scene_id": [request.scene_id], "track_id": [request.track_id], "is_ood": torch.tensor([False])}
    moved = augment_batch(batch, config, (salt,))
    for key in ("ground_truth", "history", "velocity", "acceleration"):
        assert np.allclose(moved[key][0].numpy(), getattr(m_request, key), atol=1e-4), key
    assert moved["is_ood"] is batch["is_ood"] and moved["scene_id"] == batch["scene_id"]
    assert torch.equal(batch["raster"][0], torch.from_numpy(base))  # the input batch is left alone


def test_draws_are_keyed_by_request_and_salt_and_cover_the_range():
    config = AugmentConfig(max_rotation_deg=10.0, mirror=True)
    scenes, tracks = [f"s{i // 7}" for i in range(700)], [i % 7 for i in range(700)]
    t = draw_transforms(config, scenes, tracks, (0, 1))
    again = draw_transforms(config, scenes[::-1], tracks[::-1], (0, 1)).flip(0)
    assert torch.equal(t, again)  # order does not matter
    assert not torch.equal(t, draw_transforms(config, scenes, tracks, (0, 2)))  # the epoch does
    det = torch.linalg.det(t)
    assert 0.4 < (det < 0).double().mean() < 0.6
    degrees = torch.rad2deg(torch.atan2(t[:, 0, 1], t[:, 0, 0]))  # row 0 of S R(-a) is (cos a, sin a)
    assert degrees.abs().max() <= 10.0 + 1e-9 and degrees.min() < -9.0 and degrees.max() > 9.0
    off = draw_transforms(AugmentConfig(), scenes, tracks, (0, 1))
    assert torch.equal(off, torch.eye(2, dtype=torch.float64).expand(700, 2, 2))


def test_off_changes_nothing_and_bad_settings_are_refused():
    batch = {"ground_truth": torch.ones(2, 25, 2), "scene_id": ["a", "b"], "track_id": [1, 2]}
    assert augment_batch(batch, AugmentConfig(), (0,))["ground_truth"] is batch["ground_truth"]
    with pytest.raises(BenchmarkError, match="max_rotation_deg"):
        AugmentConfig(max_rotation_deg=-1.0)
    with pytest.raises(BenchmarkError, match="channels"):
        augment_raster(torch.zeros(1, 16, 8, 8), torch.eye(2, dtype=torch.float64)[None])
