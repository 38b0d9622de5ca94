"""The embedded default benchmark as the default ground truth of the scoring commands."""

from __future__ import annotations

import logging
import os
from pathlib import Path

log = logging.getLogger(__name__)


def default_ground_truth(
    preset: str = "default", split: str = "eval", *, root: str | os.PathLike[str] | None = None, progress: bool = True
) -> Path:
    """The ground-truth file of a split of the simulated benchmark, made on first use.

    Generates the benchmark first when it is not there yet (:func:`benchmark.world.ensure_benchmark`),
    then writes ``<benchmark>/ground_truth/<split>.npz`` once (atomically) with the scene and
    trajectory tags, so later calls only read it.

    Args:
        preset: ``tiny``, ``small`` or ``default``.
        split: a named split of :func:`benchmark.data.open_split` (``eval``, ``dev``, ...).
        root: the benchmark folder; default the preset's folder in the user cache.
        progress: show progress bars while generating.

    Returns:
        The path of the ``.npz`` ground truth.
    """
    from benchmark.data import ground_truth_for
    from benchmark.formats import save_ground_truth
    from benchmark.world.generate import ensure_benchmark

    folder = Path(ensure_benchmark(preset, root=root, progress=progress))
    path = folder / "ground_truth" / f"{split}.npz"
    if not path.exists():
        log.warning("writing the %s ground truth of %s to %s (first use)", split, folder, path)
        save_ground_truth(ground_truth_for(folder, split), path)
    return path
