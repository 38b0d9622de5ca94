"""Every registered baseline, every preset: valid, finite, reproducible predictions on a tiny split.

Registering a baseline in ``baselines/registry.py`` enrols it here. Learned baselines are checked
untrained (fresh weights from the seed); training is covered by test_training.py.
"""

import numpy as np
import pytest

from baselines.predict import predict_dataset
from baselines.registry import BASELINES, get_baseline
from benchmark.data.torch_dataset import collate

from baseline_helpers import small, split

CASES = [
    pytest.param(name, preset, id=f"{name}-{preset}",
                 marks=[pytest.mark.slow] if preset == "paper" else [])
    for name in BASELINES.names() for preset in get_baseline(name).presets
]


def _batch(n, raster_size):
    data = split(n, "contract", raster_size=raster_size)
    return collate([data[i] for i in range(n)])


def _predictor(name, preset, seed=0):
    spec = get_baseline(name)
    config = spec.config(preset)
    raster = 128 if preset == "paper" else 64  # the paper ViT is built for 128-pixel rasters
    if spec.trains:
        config = small(config, raster)
    return spec.predictor(config, seed=seed), raster


@pytest.mark.parametrize(("name", "preset"), CASES)
def test_predictions_are_valid(name, preset):
    predictor, raster = _predictor(name, preset)
    batch = _batch(6, raster)
    p = predictor.predict(batch)
    b, k = 6, p.weights.shape[1]
    assert 1 <= k <= 25
    assert p.trajectories.shape == (b, k, 25, 2)
    assert p.weights.shape == (b, k)
    assert p.uncertainty.shape == (b,)
    for array in (p.trajectories, p.weights, p.uncertainty):
        assert array.dtype == np.float32
        assert np.isfinite(array).all()
    assert (p.weights >= 0).all()
    # the scorer's rule: numpy isclose defaults, in float64
    assert np.isclose(p.weights.astype(np.float64).sum(axis=1), 1.0).all()


@pytest.mark.parametrize(("name", "preset"), CASES)
def test_same_seed_gives_identical_predictions(name, preset):
    first, raster = _predictor(name, preset, seed=3)
    second, _ = _predictor(name, preset, seed=3)
    batch = _batch(4, raster)
    a, b, c = first.predict(batch), second.predict(batch), first.predict(batch)
    for x, y, z in ((a.trajectories, b.trajectories, c.trajectories), (a.weights, b.weights, c.weights),
                    (a.uncertainty, b.uncertainty, c.uncertainty)):
        np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(x, z)


@pytest.mark.parametrize(("name", "preset"), [c for c in CASES if "paper" not in c.id])
def test_a_request_gets_the_same_prediction_in_any_batch(name, preset):
    predictor, raster = _predictor(name, preset)
    whole = predictor.predict(_batch(6, raster))
    part = predictor.predict(_batch(3, raster))
    np.testing.assert_allclose(part.trajectories, whole.trajectories[:3], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(part.weights, whole.weights[:3], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(part.uncertainty, whole.uncertainty[:3], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("name", BASELINES.names())
def test_predict_dataset_keeps_every_request_in_order(name):
    spec = get_baseline(name)
    config = spec.config("tiny" if "tiny" in spec.presets else None)
    predictor = spec.predictor(small(config) if spec.trains else config, seed=0)
    data = split(10, "dataset")
    result = predict_dataset(predictor, data, batch_size=4, metadata={"method": name})
    sub = result.submission
    assert sub.n == 10
    assert list(sub.track_id) == list(range(10))
    assert list(sub.scene_id) == [data[i]["scene_id"] for i in range(10)]
    assert list(sub.is_ood) == [data[i]["is_ood"] for i in range(10)]
    assert sub.trajectories.dtype == np.float32 and sub.mode_mask.all()
    assert sub.metadata["method"] == name
    np.testing.assert_array_equal(result.ground_truth[7], data[7]["ground_truth"])
