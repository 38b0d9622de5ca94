"""``whole_scenes``: the training subsets of the recipe study and the GPU check."""

from __future__ import annotations

import numpy as np

from baselines.datasets import whole_scenes


class SceneIndex:
    """The parts of a ``RequestIndex`` that ``whole_scenes`` reads; ``select`` returns the kept scenes."""

    def __init__(self, requests_per_scene):
        self.num_scenes = len(requests_per_scene)
        self.request_scene = np.repeat(np.arange(self.num_scenes), requests_per_scene)

    def select(self, scenes):
        return set(np.flatnonzero(scenes).tolist())


def test_subsets_hold_whole_scenes_enough_requests_and_nest():
    counts = np.random.default_rng(3).integers(1, 9, size=200)
    index = SceneIndex(counts)
    small, large = whole_scenes(index, 100, seed=7), whole_scenes(index, 400, seed=7)
    # whole scenes until the request count is reached: one scene fewer would not be enough
    for kept, wanted in ((small, 100), (large, 400)):
        total = int(counts[sorted(kept)].sum())
        assert total >= wanted and min(total - counts[s] for s in kept) < wanted
    assert small < large
    assert whole_scenes(index, 100, seed=8) != small
    assert whole_scenes(index, 10**6, seed=7) == set(range(200))
