"""The leak audit: the cheap shortcuts a participant could take on a challenge copy, and how well each
tells the shifted requests.

Each shortcut turns one thing a copy holds into an uncertainty U (higher = more likely shifted), which is
scored as a detector of the shifted requests of the ground truth by the OOD ROC-AUC
(:func:`~benchmark.metrics.ood.ood_roc_auc`; 0.5 is chance, 1 a perfect detector, 0 a perfect one read
the other way). Shortcuts that need to know what in-distribution looks like measure novelty against
the participant's training data (``<reference>/train_pb``).

Two kinds:

- ``metadata``: what the copy carries besides the content of a scene: scene tags, trajectory tags,
  coordinates, map orientation, scene ids, file order, shards, write order, track ids, pedestrian
  ids, traffic-light section ids. On an honest copy each stays within its chance band.
- ``content``: what a model reads in the scene itself: file size, vehicles, pedestrians, requests,
  lanes, lane speed limits. These may tell the shift (they are part of it) and are listed for
  comparison.

The chance band is the 2.5-97.5 percentile of a shortcut's AUC when the shifted label is given to a
random set of as many scenes (a scene-level permutation: the split shifts whole scenes, and all but the
per-request shortcuts are scene features). Features a scene lacks (no lanes, no lights, no pedestrians)
take the median of the audited scenes, so that having them or not, which is content, does not count
for the metadata shortcut. A band holds 95% of chance: on an honest copy about one metadata shortcut in
twenty lands outside its band, by an amount that shrinks as the copy grows.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.data.arrays import NOW, PAST_STEPS, SCENE_TAG_FIELDS, SceneArrays
from benchmark.errors import BenchmarkError
from benchmark.formats import GroundTruth
from benchmark.metrics.ood import ood_roc_auc

AUDIT_SCHEMA_VERSION = 1
METADATA, CONTENT = "metadata", "content"
MAX_REFERENCE_SCENES = 5000  # training scenes read for the novelty shortcuts (a seeded sample beyond that)


@dataclass(frozen=True)
class ShortcutResult:
    """One shortcut's OOD ROC-AUC.

    Attributes:
        name: the shortcut (``"coordinates"``, ``"tag:track"``, ...).
        kind: ``"metadata"`` or ``"content"``.
        description: how it sets U.
        auc: OOD ROC-AUC of U over the audited requests.
        chance_low, chance_high: the 95% chance band of the AUC under scene-level permutation.
    """

    name: str
    kind: str
    description: str
    auc: float
    chance_low: float
    chance_high: float

    @property
    def within_chance(self) -> bool:
        """True when the AUC lies inside its chance band (both ends included)."""
        return self.chance_low <= self.auc <= self.chance_high


@dataclass(frozen=True)
class LeakAudit:
    """Every shortcut tried on one folder of a copy.

    Attributes:
        root: the audited dataset folder.
        folder: its scene folder (``evaluation``).
        reference: the dataset whose ``train`` folder the novelty shortcuts learn from.
        n_scenes, n_shifted_scenes: audited scenes (those with a request in the ground truth).
        n_requests, n_shifted: audited requests.
        shortcuts: one result per shortcut, metadata ones first.
        n_permutations, seed: of the chance bands.
    """

    root: Path
    folder: str
    reference: Path
    n_scenes: int
    n_shifted_scenes: int
    n_requests: int
    n_shifted: int
    shortcuts: tuple[ShortcutResult, ...]
    n_permutations: int
    seed: int

    def leaks(self) -> list[ShortcutResult]:
        """The metadata shortcuts outside their chance band."""
        return [s for s in self.shortcuts if s.kind == METADATA and not s.within_chance]

    def to_json_dict(self) -> dict[str, Any]:
        """A JSON-ready dict with ``schema_version``."""
        out = asdict(self)
        out.update(schema_version=AUDIT_SCHEMA_VERSION, root=str(self.root), reference=str(self.reference))
        return out


def lane_orientation(arrays: SceneArrays) -> float:
    """The direction of a scene's lanes modulo a quarter turn: ``arg(sum_s l_s exp(4 i a_s)) / 4`` over the
    lane segments ``s`` (length ``l_s``, direction ``a_s``), in (-pi/4, pi/4]; NaN without lane segments.
    A grid district's streets all give one value, which a fixed map orientation keeps from scene to scene."""
    lanes = arrays.lanes
    d = np.diff(lanes.values, axis=0)
    inner = np.ones(d.shape[0], bool)
    across = lanes.offsets[1:-1] - 1  # the step from a lane's last point to the next lane's first
    inner[across[(across >= 0) & (across < d.shape[0])]] = False
    d = d[inner]
    length, angle = np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])
    z = np.sum(length * np.exp(4j * angle))
    return float(np.angle(z) / 4.0) if abs(z) > 0 else math.nan


def _quarter_turn_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| modulo a quarter turn, in [0, pi/4]."""
    q = math.pi / 2
    return np.abs((a - b + q / 2) % q - q / 2)


def _nearest(values: np.ndarray, reference: np.ndarray, distance) -> np.ndarray:
    """(S,) distance from each of ``values`` (S, ...) to the nearest of ``reference`` (R, ...), in chunks."""
    if reference.shape[0] == 0:
        return np.zeros(values.shape[0])
    out = [distance(chunk[:, None], reference[None]).min(axis=1) for chunk in np.array_split(values, max(
        1, values.shape[0] // 512))]
    return np.concatenate(out) if out else np.zeros(0)


def _median_filled(values: np.ndarray) -> np.ndarray:
    finite = np.isfinite(values)
    return np.where(finite, values, np.median(values[finite]) if finite.any() else 0.0)


def _tag_mask(row: np.ndarray) -> int:
    return int(np.dot(row.astype(np.int64), 1 << np.arange(row.shape[0], dtype=np.int64)))


def _read_folder(root: Path, folder: str, keep: set[str] | None = None) -> dict[str, Any]:
    """Per-scene features of ``<root>/<folder>_pb`` (only the scenes whose ids are in ``keep``, if given)."""
    from benchmark.data.folders import list_scene_files, read_tags_file
    from benchmark.data.scene_io import read_scene_arrays

    files = list_scene_files(root, folder)
    tags = read_tags_file(root, folder, len(files))
    mtime_rank = np.argsort(np.argsort([m for _, _, m in files], kind="stable"), kind="stable")
    rows: dict[str, list] = {k: [] for k in ("scene_id", "file_order", "shard", "write_order", "size", "ego",
                                              "orientation", "vehicles", "pedestrians", "lanes", "speed_limit",
                                              "section_id", "pedestrian_id", "tags", "requests")}
    shards = sorted({rel.split("/")[1] for rel, _, _ in files})
    for i, (rel, size, _) in enumerate(files):
        arrays = read_scene_arrays(root / rel)
        if keep is not None and arrays.scene_id not in keep:
            continue
        v, p = arrays.vehicles, arrays.pedestrians
        sections = np.concatenate([arrays.lane_sections.ravel(), arrays.lights.values[:, 0],
                                   arrays.rule_sections.values[:, 0]])
        sections = sections[sections != 0]
        values = [arrays.scene_id, i, shards.index(rel.split("/")[1]), int(mtime_rank[i]), size,
                  arrays.ego.position[0, NOW], lane_orientation(arrays), int(v.valid[:, :PAST_STEPS].any(1).sum()),
                  int(p.valid[:, :PAST_STEPS].any(1).sum()), len(arrays.lanes),
                  float(np.mean(arrays.lane_max_velocity)) if len(arrays.lanes) else math.nan,
                  float(np.median(sections)) if sections.size else math.nan,
                  float(np.median(p.ids)) if p.ids.size else math.nan, tags[i],
                  {int(t): _tag_mask(row) for t, row in zip(arrays.request_track_ids, arrays.request_tags)}]
        for k, value in zip(rows, values):
            rows[k].append(value)
    return rows


def _reference(root: Path, folder: str, seed: int) -> dict[str, Any]:
    """What the training data says in-distribution looks like: tag shares, ego positions, orientations."""
    from benchmark.data.folders import list_scene_files, read_tags_file
    from benchmark.data.scene_io import read_scene_arrays

    files = list_scene_files(root, folder)
    tags = read_tags_file(root, folder, len(files))
    if not files:
        raise BenchmarkError(f"reference folder {root / (folder + '_pb')} has no scene")
    pick = np.arange(len(files))
    if len(files) > MAX_REFERENCE_SCENES:
        pick = np.sort(np.random.default_rng(seed).choice(len(files), MAX_REFERENCE_SCENES, replace=False))
    ego, orientation, combos = [], [], Counter()
    for i in pick:
        arrays = read_scene_arrays(root / files[i][0])
        ego.append(arrays.ego.position[0, NOW])
        orientation.append(lane_orientation(arrays))
        combos.update(_tag_mask(row) for row in arrays.request_tags)
    n_requests = max(sum(combos.values()), 1)
    return {"tag_share": {k: Counter(t[k] for t in tags) for k in SCENE_TAG_FIELDS}, "n_scenes": len(files),
            "ego": np.array(ego), "orientation": np.array([o for o in orientation if math.isfinite(o)]),
            "combo_share": {c: n / n_requests for c, n in combos.items()}}


def _shortcuts(scenes: dict[str, Any], ref: dict[str, Any], request_scene: np.ndarray, track_id: np.ndarray
               ) -> list[tuple[str, str, str, np.ndarray]]:
    """(name, kind, description, (N,) U) of every shortcut."""
    def per_scene(values) -> np.ndarray:
        return np.asarray(values, dtype=np.float64)[request_scene]

    out = []
    for field in SCENE_TAG_FIELDS:
        share = ref["tag_share"][field]
        novelty = [1.0 - share[t[field]] / ref["n_scenes"] for t in scenes["tags"]]
        out.append((f"tag:{field}", METADATA, f"1 - share of training scenes with the scene's {field}",
                    per_scene(novelty)))
    combos = [1.0 - ref["combo_share"].get(scenes["requests"][s][int(t)], 0.0) for s, t in zip(request_scene, track_id)]
    out.append(("trajectory tags", METADATA, "1 - share of training requests with the request's trajectory tags",
                np.array(combos)))
    ego = np.array(scenes["ego"])
    out.append(("coordinates", METADATA, "distance (m) from the ego to the nearest training scene's ego",
                per_scene(_nearest(ego, ref["ego"], lambda a, b: np.linalg.norm(a - b, axis=-1)))))
    orientation = np.array(scenes["orientation"])
    near = _nearest(np.nan_to_num(orientation), ref["orientation"], _quarter_turn_distance)
    out.append(("map orientation", METADATA, "lane direction's distance (rad, modulo a quarter turn) to the nearest "
                "training scene's", per_scene(_median_filled(np.where(np.isfinite(orientation), near, np.nan)))))
    ids = np.array(scenes["scene_id"])
    out += [
        ("scene id", METADATA, "rank of the scene id in sorted order", per_scene(np.argsort(np.argsort(ids)))),
        ("file order", METADATA, "position of the scene file in the folder's order", per_scene(scenes["file_order"])),
        ("shard", METADATA, "position of the scene's shard folder", per_scene(scenes["shard"])),
        ("write order", METADATA, "rank of the file's modification time", per_scene(scenes["write_order"])),
        ("track id", METADATA, "the request's track id", track_id.astype(np.float64)),
        ("pedestrian ids", METADATA, "median pedestrian track id of the scene",
         per_scene(_median_filled(np.array(scenes["pedestrian_id"])))),
        ("light section ids", METADATA, "median traffic-light section id of the scene",
         per_scene(_median_filled(np.array(scenes["section_id"])))),
        ("file size", CONTENT, "bytes of the scene file", per_scene(scenes["size"])),
        ("vehicles", CONTENT, "vehicles seen in the past steps", per_scene(scenes["vehicles"])),
        ("pedestrians", CONTENT, "pedestrians seen in the past steps", per_scene(scenes["pedestrians"])),
        ("requests", CONTENT, "requests of the scene", per_scene(np.bincount(request_scene, minlength=len(ids)))),
        ("lanes", CONTENT, "lanes of the scene's map", per_scene(scenes["lanes"])),
        ("lane speed limit", CONTENT, "mean max_velocity of the scene's lanes (m/s)",
         per_scene(_median_filled(np.array(scenes["speed_limit"])))),
    ]
    return out


def _chance_masks(scene_ood: np.ndarray, n_permutations: int, seed: int) -> np.ndarray:
    """(P, S) bool: ``scene_ood``'s count of shifted scenes given to random scenes, once per permutation."""
    rng = np.random.default_rng(seed)
    keys = rng.random((n_permutations, scene_ood.shape[0]))
    ranks = np.argsort(np.argsort(keys, axis=1), axis=1)
    return ranks < int(scene_ood.sum())


def _chance_band(u: np.ndarray, request_scene: np.ndarray, masks: np.ndarray) -> tuple[float, float]:
    """The 2.5-97.5 percentiles of the AUC of ``u`` over the permuted labels ``masks`` (the Mann-Whitney form)."""
    from benchmark.metrics.ranking import sort_uncertainty

    n_scenes = masks.shape[1]
    ranks = sort_uncertainty(u).average_ranks()
    rank_sum = np.bincount(request_scene, weights=ranks, minlength=n_scenes)
    counts = np.bincount(request_scene, minlength=n_scenes).astype(np.float64)
    n1 = masks @ counts
    n0 = u.shape[0] - n1
    with np.errstate(invalid="ignore", divide="ignore"):
        auc = (masks @ rank_sum - n1 * (n1 + 1) / 2) / (n1 * n0)
    auc = auc[np.isfinite(auc)]
    if not auc.size:
        return math.nan, math.nan
    low, high = np.percentile(auc, [2.5, 97.5])
    return float(low), float(high)


def _pick_folder(root: Path, gt: GroundTruth) -> str:
    from benchmark.challenge.prepare import split_folders
    from benchmark.data.folders import folder_names

    names = folder_names(root)
    if len(names) == 1:
        return names[0]
    wanted = split_folders(str(gt.metadata.get("split", "eval")))[0]
    if wanted in names:
        return wanted
    raise BenchmarkError(f"{root} has the folders {', '.join(names) or 'none'}; name the one to audit")


def audit_leaks(root: str | os.PathLike[str], ground_truth: GroundTruth, reference: str | os.PathLike[str], *,
                folder: str | None = None, reference_folder: str = "train", n_permutations: int = 2000,
                seed: int = 0) -> LeakAudit:
    """Try every shortcut on ``<root>/<folder>_pb`` against the shifted labels of ``ground_truth``.

    Args:
        root: the copy to audit: a public challenge copy, or the full dataset for comparison.
        ground_truth: ground truth of the copy's requests, keyed as in the copy (the private ground
            truth of a public copy; :func:`~benchmark.data.ground_truth_for` of the full dataset).
        reference: a dataset folder holding the participant's training data.
        folder: the scene folder to audit; default the root's only one, or the one of the ground
            truth's split.
        reference_folder: the training folder of ``reference``.
        n_permutations, seed: of the chance bands (and of the sample of training scenes, beyond
            ``MAX_REFERENCE_SCENES``).

    Raises:
        BenchmarkError: a request of the ground truth is not in the folder, the folder or the reference
            is missing, or the ground truth lacks either shifted or in-distribution requests.
    """
    root, reference = Path(root), Path(reference)
    folder = folder or _pick_folder(root, ground_truth)
    scenes = _read_folder(root, folder, keep=set(ground_truth.scene_id.tolist()))
    row = {sid: i for i, sid in enumerate(scenes["scene_id"])}
    missing = [(s, int(t)) for s, t in zip(ground_truth.scene_id.tolist(), ground_truth.track_id)
               if s not in row or int(t) not in scenes["requests"][row[s]]]
    if missing:
        raise BenchmarkError(f"{len(missing)} request(s) of the ground truth are not requested in "
                             f"{root / (folder + '_pb')}, e.g. scene {missing[0][0]} track {missing[0][1]}; "
                             "is it the ground truth of this copy?")
    is_ood = np.asarray(ground_truth.is_ood, bool)
    if is_ood.all() or not is_ood.any():
        raise BenchmarkError("the ground truth needs both shifted and in-distribution requests to audit a copy")
    request_scene = np.array([row[s] for s in ground_truth.scene_id.tolist()], dtype=np.int64)
    track_id = np.asarray(ground_truth.track_id, np.int64)
    scene_ood = np.bincount(request_scene, weights=is_ood, minlength=len(row)) > 0
    masks = _chance_masks(scene_ood, n_permutations, seed)
    results = []
    for name, kind, description, u in _shortcuts(scenes, _reference(reference, reference_folder, seed),
                                                 request_scene, track_id):
        results.append(ShortcutResult(name, kind, description, ood_roc_auc(u, is_ood),
                                      *_chance_band(u, request_scene, masks)))
    return LeakAudit(root=root, folder=folder, reference=reference, n_scenes=len(row),
                     n_shifted_scenes=int(scene_ood.sum()), n_requests=int(is_ood.shape[0]),
                     n_shifted=int(is_ood.sum()), shortcuts=tuple(results), n_permutations=n_permutations, seed=seed)
