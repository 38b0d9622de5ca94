"""CNN baseline: a MobileNetV2 encoder on the raster and an autoregressive GRU decoder, Shifts-style.

The shape of the official Shifts baseline (behavioural cloning with a MobileNetV2 encoder whose
512 features are the initial state of a GRU cell that emits one displacement per step, fed back as
the next input; robust imitative planning over an ensemble), extended so that one model is a full
Shifts predictor: K decoder runs start from the features plus a learned mode embedding, a linear head
gives the K confidences and an MLP head the scene uncertainty U. Ensembles of M seeds are combined
by :mod:`baselines.rip`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import nn

from baselines.batch import ModelOutput
from baselines.registry import BaselineSpec
from baselines.rip import EnsembleConfig
from baselines.train import TEST_AUGMENT, TrainConfig

# MobileNetV2's stages: (expansion t, output channels c, repeats n, stride of the first block s)
MOBILENET_V2_STAGES = ((1, 16, 1, 1), (6, 24, 2, 2), (6, 32, 3, 2), (6, 64, 4, 2), (6, 96, 3, 1),
                       (6, 160, 3, 2), (6, 320, 1, 1))


@dataclass(frozen=True)
class CNNConfig:
    """Architecture of one CNN member."""

    in_channels: int = 17
    width_mult: float = 1.0  # scales every MobileNetV2 channel count (rounded to multiples of 8)
    stages: tuple[tuple[int, int, int, int], ...] = MOBILENET_V2_STAGES
    stem_channels: int = 32
    head_channels: int = 1280  # the 1x1 conv before pooling; not scaled down below 1.0 as in MobileNetV2
    feature_dim: int = 512  # encoder output = GRU state, as in the Shifts devkit (model_dim_hidden)
    num_modes: int = 5
    horizon: int = 25
    use_kinematics: bool = False  # add a linear embedding of velocity and acceleration to the features


@dataclass(frozen=True)
class CNNBaselineConfig:
    """Everything ``bench run-baseline cnn`` needs: architecture, training, ensemble."""

    model: CNNConfig = field(default_factory=CNNConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    ensemble: EnsembleConfig = field(default_factory=EnsembleConfig)


def _rounded(channels: float, divisor: int = 8) -> int:
    """Round to a multiple of ``divisor`` without going more than 10% below (MobileNetV2's rule)."""
    rounded = max(divisor, int(channels + divisor / 2) // divisor * divisor)
    return rounded + divisor if rounded < 0.9 * channels else rounded


class ConvBNAct(nn.Sequential):
    """Conv2d, BatchNorm and (optionally) ReLU6."""

    def __init__(self, c_in: int, c_out: int, kernel: int = 3, stride: int = 1, groups: int = 1, act: bool = True):
        layers: list[nn.Module] = [nn.Conv2d(c_in, c_out, kernel, stride, kernel // 2, groups=groups, bias=False),
                                   nn.BatchNorm2d(c_out)]
        super().__init__(*layers, *([nn.ReLU6(inplace=True)] if act else []))


class InvertedResidual(nn.Module):
    """Expand (1x1), depthwise 3x3, project (1x1, linear); residual when shapes allow."""

    def __init__(self, c_in: int, c_out: int, stride: int, expansion: int) -> None:
        super().__init__()
        hidden = round(c_in * expansion)
        layers = [ConvBNAct(c_in, hidden, 1)] if expansion != 1 else []
        layers += [ConvBNAct(hidden, hidden, 3, stride, groups=hidden), ConvBNAct(hidden, c_out, 1, act=False)]
        self.block = nn.Sequential(*layers)
        self.residual = stride == 1 and c_in == c_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.block(x) if self.residual else self.block(x)


class MobileNetV2Encoder(nn.Module):
    """Raster (B, C, H, W) -> features (B, feature_dim)."""

    def __init__(self, cfg: CNNConfig) -> None:
        super().__init__()
        c = _rounded(cfg.stem_channels * cfg.width_mult)
        layers: list[nn.Module] = [ConvBNAct(cfg.in_channels, c, 3, 2)]
        for expansion, channels, repeats, stride in cfg.stages:
            out = _rounded(channels * cfg.width_mult)
            for i in range(repeats):
                layers.append(InvertedResidual(c, out, stride if i == 0 else 1, expansion))
                c = out
        head = _rounded(cfg.head_channels * max(1.0, cfg.width_mult))
        layers.append(ConvBNAct(c, head, 1))
        self.features = nn.Sequential(*layers)
        self.fc = nn.Linear(head, cfg.feature_dim)

    def forward(self, raster: torch.Tensor) -> torch.Tensor:
        # channels-last (NHWC): the CPU and GPU depthwise convolutions are faster in that layout
        # (figures in docs/training.md)
        x = raster.contiguous(memory_format=torch.channels_last)
        return self.fc(self.features(x).mean(dim=(-2, -1)))


class CNNModel(nn.Module):
    """One member of the CNN baseline (interface of :mod:`baselines.predict`)."""

    noise_shape = None  # deterministic decoder

    def __init__(self, config: CNNConfig) -> None:
        super().__init__()
        self.config = config
        d = config.feature_dim
        self.encoder = MobileNetV2Encoder(config)
        self.kinematics = nn.Linear(4, d) if config.use_kinematics else None
        self.mode_embedding = nn.Parameter(torch.randn(config.num_modes, d) * 0.1)
        self.gru = nn.GRUCell(input_size=2, hidden_size=d)
        self.step = nn.Linear(d, 2)  # per-step displacement, metres
        self.confidence = nn.Linear(d, config.num_modes)
        self.uncertainty = nn.Sequential(nn.Linear(d, 128), nn.GELU(), nn.Linear(128, 1))

    def forward(self, raster: torch.Tensor, kinematics: torch.Tensor, noise: torch.Tensor | None = None) -> ModelOutput:
        """Args: raster (B, C, H, W); kinematics (B, 4); noise unused. Returns a ModelOutput."""
        cfg = self.config
        z = self.encoder(raster)  # (B, D)
        if self.kinematics is not None:
            z = z + self.kinematics(kinematics)
        b = z.shape[0]
        h = (z[:, None] + self.mode_embedding).reshape(b * cfg.num_modes, -1)  # (B*K, D)
        position = z.new_zeros(b * cfg.num_modes, 2, dtype=torch.float32)  # float32 even under bf16 autocast
        path = []
        for _ in range(cfg.horizon):  # autoregressive: the last position is the next input
            h = self.gru(position.to(h.dtype), h)
            position = position + self.step(h).float()
            path.append(position)
        trajectories = torch.stack(path, dim=1).view(b, cfg.num_modes, cfg.horizon, 2)  # (B, K, T, 2)
        return ModelOutput(trajectories, self.confidence(z), self.uncertainty(z).squeeze(-1))


def build(config: CNNBaselineConfig, seed: int) -> CNNModel:
    """A freshly initialised member; the same seed always gives the same weights."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return CNNModel(config.model).to(memory_format=torch.channels_last)  # the encoder's layout


SPEC = BaselineSpec(
    name="cnn",
    description="MobileNetV2 raster encoder + autoregressive GRU decoder, K modes, U head; RIP over seeds",
    config_cls=CNNBaselineConfig,
    presets={
        # the Shifts devkit's defaults: 512 features, batch 512, lr 1e-3 with 1 warm-up epoch, 100 epochs,
        # no weight decay, RIP over 3 members
        "paper": CNNBaselineConfig(
            CNNConfig(),
            TrainConfig(adamw_epochs=100, sgd_epochs=0, global_batch_size=512, adamw_lr=1e-3, weight_decay=0.0,
                        warmup_epochs=1.0, grad_clip_norm=None),
            EnsembleConfig(size=3),
        ),
        # trains in about 45 minutes on 2 cores; the kinematics input makes up for the short training. Its
        # schedule is the recipe study's choice (docs/training.md): AdamW at 4e-3, 8 epochs, the samples
        # of vit_transformer cpu_small's 8 at about its cost per sample
        "cpu": CNNBaselineConfig(
            CNNConfig(width_mult=0.35, stages=MOBILENET_V2_STAGES[:5], head_channels=256, feature_dim=128,
                      use_kinematics=True),
            TrainConfig(adamw_epochs=8, sgd_epochs=0, global_batch_size=64, adamw_lr=4e-3, weight_decay=0.0,
                        warmup_epochs=1.0),
        ),
        # seconds, for tests and smoke runs; two members so that RIP runs too
        "tiny": CNNBaselineConfig(
            CNNConfig(width_mult=0.25, stages=MOBILENET_V2_STAGES[:3], head_channels=64, feature_dim=32,
                      use_kinematics=True),
            TrainConfig(adamw_epochs=2, sgd_epochs=0, global_batch_size=16, adamw_lr=3e-3, weight_decay=0.0,
                        warmup_epochs=0.2, augment=TEST_AUGMENT),
            EnsembleConfig(size=2),
        ),
    },
    default_preset="cpu",
    factory=build,
    trains=True,
)
