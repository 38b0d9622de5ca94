"""Small constructed benchmarks for the leaderboard tests: ground truth plus submissions of known quality."""

from __future__ import annotations

import numpy as np
from benchmark.formats import GroundTruth, Submission
from benchmark.formats.types import HORIZON_STEPS

N_SCENES = 80
PER_SCENE = 4
SHIFTED_SCENES = 30  # the last scenes are the shifted ones


def make_ground_truth(seed: int = 0) -> GroundTruth:
    """N_SCENES * PER_SCENE requests on straight-ish paths, the last SHIFTED_SCENES scenes shifted, with tags."""
    rng = np.random.default_rng(seed)
    n = N_SCENES * PER_SCENE
    scene = np.repeat(np.array([f"scene-{i:03d}" for i in range(N_SCENES)]), PER_SCENE)
    is_ood = np.repeat(np.arange(N_SCENES) >= N_SCENES - SHIFTED_SCENES, PER_SCENE)
    t = np.arange(1, HORIZON_STEPS + 1) * 0.2
    speed = rng.uniform(2.0, 12.0, n)
    curve = rng.normal(0.0, 0.05, n)
    trajectory = np.stack([speed[:, None] * t, curve[:, None] * (speed[:, None] * t) ** 2], axis=-1)
    tags = {
        "track": np.where(is_ood, "AnnArbor", "Moscow"),
        "precipitation": np.repeat(rng.choice(["kNoPrecipitation", "kRain", "kSnow"], N_SCENES, p=[0.7, 0.25, 0.05]),
                                   PER_SCENE),
        "day_time": np.repeat(rng.choice(["kMorning", "kNight"], N_SCENES), PER_SCENE),
        "kMoveLeft": rng.random(n) < 0.05,
        "kMoveForward": rng.random(n) < 0.8,
    }
    return GroundTruth(scene_id=scene, track_id=np.tile(np.arange(1, PER_SCENE + 1), N_SCENES).astype(np.int64),
                       trajectory=trajectory, is_ood=is_ood, tags=tags, metadata={"source": "constructed"})


def noisy_submission(gt: GroundTruth, noise_m: float, seed: int, metadata: dict | None = None,
                     informative: bool = True) -> Submission:
    """Three modes around the truth with Gaussian noise of ``noise_m`` metres (x2 on shifted requests).

    With ``informative`` the uncertainty is the mode-0 error plus a little noise; otherwise constant.
    """
    rng = np.random.default_rng(seed)
    n = gt.n
    scale = noise_m * np.where(gt.is_ood, 2.0, 1.0)[:, None, None, None]
    offsets = rng.normal(0.0, 1.0, (n, 3, 1, 2)) * scale  # one offset per mode, constant over time
    trajectories = (gt.trajectory[:, None] + offsets).astype(np.float32)
    error = np.linalg.norm(offsets[:, 0, 0], axis=-1)
    uncertainty = error + rng.normal(0, 0.05, n) if informative else np.zeros(n)
    return Submission(
        scene_id=gt.scene_id.copy(), track_id=gt.track_id.copy(), trajectories=trajectories,
        weights=np.tile(np.array([0.6, 0.3, 0.1], np.float32), (n, 1)), uncertainty=uncertainty.astype(np.float32),
        mode_mask=np.ones((n, 3), bool), is_ood=None, metadata=metadata or {},
    )
