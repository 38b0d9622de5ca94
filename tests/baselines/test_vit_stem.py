"""The ViT's convolutional stem (the hybrid): stride-2 convolutions, then the patchify of what is left."""

import dataclasses

import pytest
import torch

from baselines.batch import model_inputs
from baselines.predict import ModelPredictor, predict_dataset
from baselines.registry import get_baseline
from baselines.train import train
from baselines.vit_transformer import ViTConfig
from benchmark.data.torch_dataset import collate
from benchmark.errors import BenchmarkError

from baseline_helpers import small, split

# (patch_size, stem channels): every final patchify from the patch itself down to 1 x 1
SHAPES = [(16, ()), (16, (8,)), (16, (8, 16)), (16, (8, 16, 32)), (16, (8, 16, 32, 32)), (8, (8, 16)),
          (8, (8, 16, 32)), (32, (8, 16))]


def _config(patch, stem):
    spec = get_baseline("vit_transformer")
    config = small(spec.config("tiny"))
    return spec, dataclasses.replace(config, model=dataclasses.replace(config.model, patch_size=patch, stem=stem))


@pytest.mark.parametrize(("patch", "stem"), SHAPES, ids=[f"p{p}-stem{len(s)}" for p, s in SHAPES])
def test_a_stem_with_any_final_patchify_gives_the_tokens_of_the_patch_size(patch, stem):
    spec, config = _config(patch, stem)
    model = spec.factory(config, 0)
    data = split(4, "stem")
    batch = collate([data[i] for i in range(4)])
    inputs = model_inputs(batch, "cpu", model.noise_shape, (0, 1))
    tokens = model.encoder(inputs.raster)
    assert tokens.shape == (4, 1 + (config.model.raster_size // patch) ** 2, config.model.n_embd)
    final = patch // 2 ** len(stem)
    assert model.encoder.patch.kernel_size == (final, final) and len(model.encoder.stem) == 3 * len(stem)
    out = model(*inputs)
    assert out.trajectories.shape == (4, 5, 25, 2) and torch.isfinite(out.trajectories).all()


@pytest.mark.parametrize(("patch", "stem"), [(16, (8, 16)), (8, (8, 16, 32))])
def test_a_hybrid_trains_and_predicts(patch, stem, tmp_path):
    spec, config = _config(patch, stem)
    model = spec.factory(config, 0)
    result = train(model, config.train, split(32, "train"), split(8, "dev"), out_dir=tmp_path, seed=0)
    assert len(result.history) == 2 and result.history[-1].loss < result.history[0].loss
    prediction = predict_dataset(ModelPredictor([model], seed=0), split(8, "eval"))
    assert prediction.submission.n == 8 and prediction.submission.trajectories.shape == (8, 5, 25, 2)


def test_a_stem_deeper_than_the_patch_allows_is_refused():
    with pytest.raises(BenchmarkError, match="a stem of 3 stride-2 convolutions needs a patch_size divisible by 8"):
        ViTConfig(patch_size=4, raster_size=64, stem=(8, 8, 8))
