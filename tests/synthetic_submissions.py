"""Random but valid submission and ground-truth arrays, for tests, examples and speed benchmarks.

Not a model of driving: ground truth is a random walk of velocities, predictions are the truth plus
per-mode noise whose scale is also the request's uncertainty (so uncertainty is informative), and
shifted requests (whole scenes) get twice the noise.
"""

from __future__ import annotations

import numpy as np

from benchmark.formats.types import HORIZON_STEPS, STEP_S


def synthetic_arrays(
    n: int,
    k: int = 5,
    *,
    n_scenes: int | None = None,
    ood_fraction: float = 0.3,
    seed: int = 0,
    first_scene: int = 0,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Submission and ground-truth arrays under their ``.npz`` names.

    Args:
        n: number of requests N.
        k: modes per request K.
        n_scenes: number of scenes (requests are spread evenly, in order); default ``ceil(n / 12)``.
        ood_fraction: share of scenes marked shifted (``is_ood``) in the ground truth.
        seed: seed of the generator.
        first_scene: number of the first scene (``scene_<first_scene>``), to build large sets in slices.

    Returns:
        ``(submission, ground_truth)``: dicts of arrays; trajectories (N, K, 25, 2) float32, weights
        (N, K) float32 summing to 1, uncertainty (N,) float32; ground-truth trajectory (N, 25, 2)
        float64, is_ood (N,) bool.
    """
    rng = np.random.default_rng(seed)
    n_scenes = n_scenes or max(1, -(-n // 12))
    scene_of = np.arange(n) * n_scenes // n
    scene_id = np.char.add("scene_", (scene_of + first_scene).astype(str))
    track_id = (np.arange(n) - np.searchsorted(scene_of, scene_of)).astype(np.int64) + 1
    is_ood = (rng.random(n_scenes) < ood_fraction)[scene_of]

    speed = rng.uniform(0.0, 15.0, size=(n, 1, 1))
    velocity = speed * np.stack([np.ones((n, HORIZON_STEPS)), np.zeros((n, HORIZON_STEPS))], axis=-1)
    velocity += np.cumsum(rng.normal(0.0, 0.3, size=(n, HORIZON_STEPS, 2)), axis=1)
    truth = np.cumsum(velocity * STEP_S, axis=1)  # (N, T, 2) metres

    scale = rng.uniform(0.2, 2.0, size=n) * np.where(is_ood, 2.0, 1.0)
    noise = rng.normal(size=(n, k, HORIZON_STEPS, 2)).cumsum(axis=2) * (scale[:, None, None, None] / 5.0)
    predictions = (truth[:, None] + noise).astype(np.float32)
    weights = rng.dirichlet(np.ones(k), size=n).astype(np.float32)

    submission = {
        "scene_id": scene_id,
        "track_id": track_id,
        "trajectories": predictions,
        "weights": weights,
        "uncertainty": scale.astype(np.float32),
    }
    ground_truth = {"scene_id": scene_id, "track_id": track_id, "trajectory": truth, "is_ood": is_ood}
    return submission, ground_truth
