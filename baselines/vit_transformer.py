"""ViT-transformer baseline: the shape of the winning Shifts 2021 entry (SBteam).

A ViT encodes the multi-channel raster (patch-embedding convolution, CLS token, learned positions,
pre-norm blocks); its CLS token is projected to a 512-d latent. The latent is repeated K = 5 times and
each copy is concatenated with 8-d N(0, 1) noise to form K mode tokens; a pre-norm transformer decoder
lets the mode tokens attend to each other (self-attention) and to the projected encoder tokens
(cross-attention). MLP heads give each mode's 25 x 2 trajectory (as per-step displacements, summed
into positions) and confidence, and the mean mode token the scene uncertainty U. The loss
(:mod:`baselines.losses`) is the mixture cNLL plus the RMSE of U against it. The decoder has no mode
embedding: the noise alone tells the modes apart, so at evaluation the noise comes from a generator
keyed by request (:mod:`baselines.batch`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from baselines.batch import ModelOutput
from baselines.registry import BaselineSpec
from baselines.rip import EnsembleConfig
from baselines.train import TEST_AUGMENT, TrainConfig
from benchmark.errors import BenchmarkError


@dataclass(frozen=True)
class ViTConfig:
    """Architecture of the ViT-transformer; the defaults are the paper preset."""

    in_channels: int = 17
    raster_size: int = 128  # pixels per side; must be a multiple of patch_size
    patch_size: int = 16  # ViT-B/16: 8 x 8 = 64 patches of 16 m x 16 m
    n_layer: int = 12  # ViT-Base
    n_head: int = 12
    n_embd: int = 768
    mlp_ratio: int = 4
    latent_dim: int = 512  # encoder output and decoder width
    noise_dim: int = 8  # N(0, 1) noise per mode token, the only thing that tells the modes apart
    num_modes: int = 5
    horizon: int = 25
    dec_layer: int = 8
    dec_head: int = 8
    dec_ff: int = 2048
    dropout: float = 0.0  # none, so that a DDP run follows a single-process run exactly
    use_kinematics: bool = False  # add a linear embedding of velocity and acceleration to the latent
    # convolutional stem (a hybrid, not the paper's ViT): one 3x3 stride-2 conv + BatchNorm + ReLU per entry,
    # with that many output channels, then a patchify of patch_size / 2**len(stem) pixels; () is pure patchify
    stem: tuple[int, ...] = ()
    # a learned embedding per mode slot added to the mode tokens (DETR's object queries; not the seed's
    # decoder, whose modes differ only by their noise): the slots need not be told apart by the noise alone
    mode_queries: bool = False
    # what the uncertainty head reads: "modes", the mean of the decoded mode tokens (the seed's; they carry
    # each request's noise), or "latent", the encoder's latent with the kinematics (a function of the
    # input alone, as the CNN's U; not the seed's decoder)
    uncertainty_from: str = "modes"

    def __post_init__(self) -> None:
        if self.raster_size % self.patch_size:
            raise BenchmarkError(f"raster_size {self.raster_size} is not a multiple of patch_size {self.patch_size}")
        if self.patch_size % 2 ** len(self.stem):
            raise BenchmarkError(f"a stem of {len(self.stem)} stride-2 convolutions needs a patch_size divisible by "
                                 f"{2 ** len(self.stem)}; got {self.patch_size}")
        if self.uncertainty_from not in ("modes", "latent"):
            raise BenchmarkError(f"uncertainty_from must be 'modes' or 'latent'; got {self.uncertainty_from!r}")
        if self.n_embd % self.n_head or self.latent_dim % self.dec_head:
            raise BenchmarkError(f"widths must divide by heads; got n_embd {self.n_embd} / n_head {self.n_head}, "
                                 f"latent_dim {self.latent_dim} / dec_head {self.dec_head}")


@dataclass(frozen=True)
class ViTBaselineConfig:
    """Everything ``bench run-baseline vit_transformer`` needs: architecture, training, ensemble."""

    model: ViTConfig = field(default_factory=ViTConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    ensemble: EnsembleConfig = field(default_factory=EnsembleConfig)


class Attention(nn.Module):
    """Multi-head attention of ``x`` (B, N, D) over ``context`` (B, M, D) (itself when None)."""

    def __init__(self, dim: int, n_head: int, dropout: float) -> None:
        super().__init__()
        self.n_head, self.dropout = n_head, dropout
        self.query = nn.Linear(dim, dim)
        self.key_value = nn.Linear(dim, 2 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        context = x if context is None else context
        b, n, d = x.shape
        q = self.query(x).view(b, n, self.n_head, d // self.n_head).transpose(1, 2)  # (B, H, N, d/H)
        k, v = self.key_value(context).view(b, -1, 2, self.n_head, d // self.n_head).permute(2, 0, 3, 1, 4)
        y = F.scaled_dot_product_attention(q, k, v, dropout_p=self.dropout if self.training else 0.0)
        return self.proj(y.transpose(1, 2).reshape(b, n, d))


class MLP(nn.Sequential):
    """Linear, GELU, Linear (, dropout)."""

    def __init__(self, dim: int, hidden: int, out: int, dropout: float = 0.0) -> None:
        super().__init__(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, out), nn.Dropout(dropout))


class EncoderBlock(nn.Module):
    """Pre-norm transformer block: x + attn(ln(x)), then x + mlp(ln(x))."""

    def __init__(self, dim: int, n_head: int, ff: int, dropout: float) -> None:
        super().__init__()
        self.ln_1, self.attn = nn.LayerNorm(dim), Attention(dim, n_head, dropout)
        self.ln_2, self.mlp = nn.LayerNorm(dim), MLP(dim, ff, dim, dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.ln_1(x))
        return x + self.mlp(self.ln_2(x))


class DecoderBlock(nn.Module):
    """Pre-norm decoder block: self-attention among mode tokens, cross-attention to memory, MLP."""

    def __init__(self, dim: int, n_head: int, ff: int, dropout: float) -> None:
        super().__init__()
        self.ln_1, self.self_attn = nn.LayerNorm(dim), Attention(dim, n_head, dropout)
        self.ln_2, self.cross_attn = nn.LayerNorm(dim), Attention(dim, n_head, dropout)
        self.ln_3, self.mlp = nn.LayerNorm(dim), MLP(dim, ff, dim, dropout)

    def forward(self, x: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        x = x + self.self_attn(self.ln_1(x))
        x = x + self.cross_attn(self.ln_2(x), memory)
        return x + self.mlp(self.ln_3(x))


def conv_stem(in_channels: int, channels: tuple[int, ...]) -> nn.Sequential:
    """3x3 stride-2 convolutions with BatchNorm and ReLU, one per entry of ``channels`` (empty: identity).

    The convolutional stem of "Early convolutions help transformers see better" (Xiao et al. 2021), in
    place of the first stages of the patchify: each conv halves the resolution, the final patchify takes
    what is left of the patch.
    """
    layers: list[nn.Module] = []
    for c in channels:
        layers += [nn.Conv2d(in_channels, c, 3, 2, 1, bias=False), nn.BatchNorm2d(c), nn.ReLU(inplace=True)]
        in_channels = c
    return nn.Sequential(*layers)


class ViTEncoder(nn.Module):
    """Raster (B, C, H, W) -> tokens (B, 1 + P, n_embd), CLS first, final LayerNorm applied."""

    def __init__(self, cfg: ViTConfig) -> None:
        super().__init__()
        patches = (cfg.raster_size // cfg.patch_size) ** 2
        self.stem = conv_stem(cfg.in_channels, cfg.stem)
        final = cfg.patch_size // 2 ** len(cfg.stem)  # the patchify left after the stem's strides
        self.patch = nn.Conv2d(cfg.stem[-1] if cfg.stem else cfg.in_channels, cfg.n_embd, final, final)
        self.cls = nn.Parameter(torch.zeros(1, 1, cfg.n_embd))
        self.position = nn.Parameter(torch.randn(1, 1 + patches, cfg.n_embd) * 0.02)
        self.blocks = nn.ModuleList(EncoderBlock(cfg.n_embd, cfg.n_head, cfg.mlp_ratio * cfg.n_embd, cfg.dropout)
                                    for _ in range(cfg.n_layer))
        self.ln_f = nn.LayerNorm(cfg.n_embd)

    def forward(self, raster: torch.Tensor) -> torch.Tensor:
        # channels-last (NHWC): the CPU patchify convolution is ~4x faster in that layout (docs/training.md)
        x = raster.contiguous(memory_format=torch.channels_last)
        x = self.patch(self.stem(x)).flatten(2).transpose(1, 2)  # (B, P, n_embd)
        if x.shape[1] + 1 != self.position.shape[1]:
            raise BenchmarkError(f"raster of {tuple(raster.shape[-2:])} pixels gives {x.shape[1]} patches; "
                                 f"the model was built for {self.position.shape[1] - 1}")
        x = torch.cat([self.cls.expand(x.shape[0], -1, -1), x], dim=1) + self.position  # (B, 1+P, n_embd)
        for block in self.blocks:
            x = block(x)
        return self.ln_f(x)


class ViTTransformerModel(nn.Module):
    """The ViT-transformer (interface of :mod:`baselines.predict`)."""

    def __init__(self, config: ViTConfig) -> None:
        super().__init__()
        self.config = cfg = config
        d = cfg.latent_dim
        self.noise_shape = (cfg.num_modes, cfg.noise_dim)
        self.encoder = ViTEncoder(cfg)
        self.latent = nn.Linear(cfg.n_embd, d)  # CLS token -> latent
        self.memory = nn.Linear(cfg.n_embd, d)  # all tokens -> cross-attention memory
        self.kinematics = nn.Linear(4, d) if cfg.use_kinematics else None
        self.mode_in = nn.Linear(d + cfg.noise_dim, d)
        self.mode_query = nn.Parameter(torch.randn(cfg.num_modes, d) * 0.02) if cfg.mode_queries else None
        self.blocks = nn.ModuleList(DecoderBlock(d, cfg.dec_head, cfg.dec_ff, cfg.dropout)
                                    for _ in range(cfg.dec_layer))
        self.ln_f = nn.LayerNorm(d)
        self.trajectory_head = MLP(d, d, cfg.horizon * 2)
        self.confidence_head = MLP(d, d // 2, 1)
        self.uncertainty_head = MLP(d, d // 2, 1)
        self.apply(self._init_weights)
        for name, p in self.named_parameters():  # scaled init of residual projections (GPT-2)
            if name.endswith(("proj.weight", "mlp.2.weight")):
                nn.init.normal_(p, mean=0.0, std=0.02 / math.sqrt(2 * (cfg.n_layer + cfg.dec_layer)))

    @staticmethod
    def _init_weights(module: nn.Module) -> None:
        if isinstance(module, (nn.Linear, nn.Conv2d)):
            nn.init.normal_(module.weight, mean=0.0, std=0.02)
            if module.bias is not None:
                nn.init.zeros_(module.bias)

    def forward(self, raster: torch.Tensor, kinematics: torch.Tensor, noise: torch.Tensor | None = None) -> ModelOutput:
        """Args: raster (B, C, H, W); kinematics (B, 4); noise (B, K, noise_dim), drawn here when None."""
        cfg = self.config
        tokens = self.encoder(raster)  # (B, 1+P, n_embd)
        latent = self.latent(tokens[:, 0])  # (B, D)
        if self.kinematics is not None:
            latent = latent + self.kinematics(kinematics)
        b = latent.shape[0]
        if noise is None:
            noise = torch.randn(b, cfg.num_modes, cfg.noise_dim, device=latent.device)
        modes = torch.cat([latent[:, None].expand(b, cfg.num_modes, -1), noise.to(latent.dtype)], dim=-1)  # (B, K, D+8)
        x = self.mode_in(modes)  # (B, K, D)
        if self.mode_query is not None:
            x = x + self.mode_query
        memory = self.memory(tokens)  # (B, 1+P, D)
        for block in self.blocks:
            x = block(x, memory)
        x = self.ln_f(x)
        steps = self.trajectory_head(x).view(b, cfg.num_modes, cfg.horizon, 2)  # (B, K, T, 2) per-step displacements
        trajectories = steps.float().cumsum(dim=2)  # positions, float32 under autocast; the head stays metre-sized
        logits = self.confidence_head(x).squeeze(-1)  # (B, K)
        u_input = latent if cfg.uncertainty_from == "latent" else x.mean(dim=1)
        return ModelOutput(trajectories, logits, self.uncertainty_head(u_input).squeeze(-1))


def build(config: ViTBaselineConfig, seed: int) -> ViTTransformerModel:
    """A freshly initialised model; the same seed always gives the same weights."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return ViTTransformerModel(config.model).to(memory_format=torch.channels_last)  # the patchify's layout


SPEC = BaselineSpec(
    name="vit_transformer",
    description="ViT raster encoder + transformer decoder over 5 noise-seeded mode tokens, U head (Shifts winner)",
    config_cls=ViTBaselineConfig,
    presets={
        # ViT-Base encoder, 8-layer decoder; AdamW 40 epochs then SGD with warm restarts 40 epochs, batch 1024
        "paper": ViTBaselineConfig(
            ViTConfig(),
            TrainConfig(adamw_epochs=40, sgd_epochs=40, global_batch_size=1024, adamw_lr=1e-4, weight_decay=1e-2,
                        warmup_epochs=1.0, sgd_lr=1e-3, restart_epochs=10),
        ),
        # the same architecture at CPU size; its schedule is the recipe study's choice (docs/training.md):
        # AdamW at 1.5e-3 to the end, no SGD phase; 8 epochs, the CNN's cpu preset's samples at its cost
        # per sample (bench_baselines.py --train-loop: the same to 1-8% in one process)
        "cpu_small": ViTBaselineConfig(
            ViTConfig(n_layer=4, n_head=4, n_embd=128, latent_dim=128, dec_layer=2, dec_head=4, dec_ff=256,
                      use_kinematics=True),
            TrainConfig(adamw_epochs=8, sgd_epochs=0, global_batch_size=64, adamw_lr=1.5e-3, weight_decay=1e-2,
                        warmup_epochs=1.0, sgd_lr=1e-3, restart_epochs=1),
        ),
        # seconds, for tests and smoke runs
        "tiny": ViTBaselineConfig(
            ViTConfig(patch_size=32, n_layer=1, n_head=2, n_embd=32, latent_dim=32, dec_layer=1, dec_head=2,
                      dec_ff=64, use_kinematics=True),
            TrainConfig(adamw_epochs=1, sgd_epochs=1, global_batch_size=16, adamw_lr=3e-3, weight_decay=1e-2,
                        warmup_epochs=0.2, sgd_lr=1e-3, restart_epochs=1, augment=TEST_AUGMENT),
        ),
    },
    default_preset="cpu_small",
    factory=build,
    trains=True,
)
