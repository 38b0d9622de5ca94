"""The subset-level extension figures of an evaluation (``docs/metrics.md``, "Extensions").

Per subset: Waymo's mAP and soft mAP at 3 s and 5 s (``waymo_map_{h}s``, ``waymo_soft_map_{h}s``), the
expected calibration error of the mode weights with its reliability diagram (``mode_ece``), and the
Spearman correlation of U with cNLL and with minADE (``spearman_u_cnll``, ``spearman_u_min_ade``); on the
full set, the area under the precision-recall curve of U for shifted requests (``ood_pr_auc``). Each is
a :class:`~benchmark.results.SetMetric`. What they share across subsets (the modes ranked by weight, the
hit flags, the mAP samples) is computed once, by :func:`figure_inputs`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from benchmark import metrics
from benchmark.json_values import json_number
from benchmark.results import SetMetric

SPEARMAN_METRICS = ("cnll", "min_ade")  # the errors U is correlated with


def set_metric_names(horizons_s: tuple[int, ...]) -> dict[str, bool]:
    """Every subset-level extension for the Waymo horizons ``horizons_s`` -> whether lower is better."""
    names = {f"waymo_{kind}_{h}s": False for h in horizons_s for kind in ("map", "soft_map")}
    names["mode_ece"] = True
    names.update({f"spearman_u_{m}": False for m in SPEARMAN_METRICS})
    names["ood_pr_auc"] = False
    return names


@dataclass(frozen=True, eq=False)
class FigureInputs:
    """What every subset's figures are computed from, in ground-truth row order.

    Attributes:
        ranked: every valid mode ranked by weight (:func:`benchmark.metrics.rank_modes`).
        is_hit: (M,) bool per ranked mode: whether it is its request's hit (least ADE).
        map_samples: horizon (s) -> the mAP samples of that horizon.
        trajectory_type: (N,) int8 Waymo trajectory type of each ground truth.
    """

    ranked: metrics.RankedModes
    is_hit: np.ndarray
    map_samples: Mapping[int, metrics.MapSamples]
    trajectory_type: np.ndarray


def figure_inputs(weights: np.ndarray, mode_mask: np.ndarray | None, hit_mode: np.ndarray,
                  matches: Mapping[int, np.ndarray], ground_truth: np.ndarray) -> FigureInputs:
    """The shared inputs of the subset figures.

    Args:
        weights: (N, K) mode weights. mode_mask: (N, K) bool or None (all modes real).
        hit_mode: (N,) each request's hit. matches: horizon (s) -> (N, K) Waymo matches.
        ground_truth: (N, T, 2) positions, metres.
    """
    ranked = metrics.rank_modes(weights, mode_mask)
    types = metrics.trajectory_types(ground_truth)
    samples = metrics.map_samples(ranked, dict(matches), weights, types)
    return FigureInputs(ranked, ranked.mode == hit_mode[ranked.request], samples, types)


def subset_figures(inputs: FigureInputs, rows: np.ndarray, values: Mapping[str, np.ndarray], uncertainty: np.ndarray,
                   order: metrics.UncertaintyOrder, is_ood: np.ndarray | None,
                   error_orders: Mapping[str, metrics.UncertaintyOrder] | None = None) -> dict[str, SetMetric]:
    """The subset-level extensions of the requests ``rows`` selects.

    Args:
        inputs: :func:`figure_inputs` of the whole evaluation.
        rows: (N,) bool, the subset (at least one request).
        values: the per-request metrics of the subset's requests, in row order.
        uncertainty: the subset's (n,) U; order: its sort.
        is_ood: the subset's (n,) shifted flags where the OOD PR-AUC is reported (the full set with both
            classes), else None.
        error_orders: sorts of the subset's ``values`` of :data:`SPEARMAN_METRICS` already at hand.
    """
    out: dict[str, SetMetric] = {}
    every = bool(rows.all())  # the full set: no selection to make
    for (h, soft), result in metrics.mean_average_precisions(inputs.map_samples, None if every else rows).items():
        out[f"waymo_{'soft_map' if soft else 'map'}_{h}s"] = SetMetric(json_number(result.value), False,
                                                                        buckets=result.buckets)
    confidence, is_hit = inputs.ranked.confidence, inputs.is_hit
    if not every:
        selected = rows[inputs.ranked.request]
        confidence, is_hit = confidence[selected], is_hit[selected]
    diagram = metrics.reliability(confidence, is_hit, descending=True)
    bins = tuple((float(c), float(f), int(n)) for c, f, n in zip(diagram.confidence, diagram.frequency, diagram.count))
    out["mode_ece"] = SetMetric(json_number(diagram.ece), True, bins=bins)
    for m in SPEARMAN_METRICS:
        rho = metrics.spearman(uncertainty, values[m], x_order=order, y_order=(error_orders or {}).get(m))
        out[f"spearman_u_{m}"] = SetMetric(json_number(rho), False)
    if is_ood is not None:
        out["ood_pr_auc"] = SetMetric(json_number(metrics.ood_pr_auc(uncertainty, is_ood, order=order)), False,
                                      chance=float(np.mean(is_ood)))
    return out
