"""Calibration of the CNN's cost map: the expected class against the true class (issue 38).

The CNN planner's cost is the network's expected class index over the feasible classes
(:func:`replicate.planner.expected_classes`, rule ``"feasible_expectation"``, the expected
cost of Sec. IV-A on the scale of eq. 2's ``alpha_d``). An expectation shrinks toward the middle
classes wherever the network is unsure, so its map can have less contrast than the exact
oracle's, and eq. 2's distance term then outweighs it. This module measures that on the
validation split and fits the remedy the issue names:

- :func:`reliability_curve`: per bin of the expected class, the mean true class (the label's
  fractional class index, :meth:`replicate.rebalance.ClassTable.fractional_classes`, the oracle
  planner's scale) and the cells in the bin;
- :class:`replicate.monotone.MonotoneMap`: isotonic regression of the true class on the
  expected class (pool adjacent violators over fine bins, weighted by their cells), a
  non-decreasing piecewise-linear map kept as knots. It is the CNN planner's cost rule
  ``"calibrated"``: ``map(feasible expectation)``, carried in the checkpoint
  (``"calibration"``) and in the ONNX file's metadata (docs/onnx.md);
- :func:`fit_calibration` fits it on a network's validation patches (every foot), over the
  cells the planner treats as feasible (the most likely class is not the infeasible one) whose
  label is feasible: the cells among which eq. 1 chooses.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from replicate.checkpoint import load_checkpoint, save_checkpoint
from replicate.contrast import map_contrast
from replicate.evaluate import nominal_cell
from replicate.foot import FootShape
from replicate.labels import level_costs
from replicate.monotone import MonotoneMap, binned_means
from replicate.planner import CnnPlanner
from replicate.shards import Dataset

__all__ = [
    "CALIBRATION_TARGETS",
    "ReliabilityCurve",
    "calibrate_checkpoint",
    "fit_calibration",
    "fit_contrast_stretch",
    "reliability_curve",
    "validation_pairs",
]


#: What :func:`calibrate_checkpoint` fits: the isotonic map onto the mean true class (the
#: default) or the stretch that gives the labels' spread near the nominal.
CALIBRATION_TARGETS = ("isotonic", "contrast")


@dataclass(frozen=True)
class ReliabilityCurve:
    """The mean true class per bin of the expected class (empty bins left out)."""

    expected: np.ndarray  # (B,) mean expected class of the bin's cells
    true: np.ndarray  # (B,) mean true (fractional) class of the bin's cells
    cells: np.ndarray  # (B,) cells in the bin
    edges: np.ndarray  # (B + 1,) the bins' edges [classes]

    def gap(self) -> float:
        """The cell-weighted mean |true - expected| [classes]: 0 for a calibrated map."""
        return float(np.average(np.abs(self.true - self.expected), weights=self.cells))


def reliability_curve(
    expected: np.ndarray, true: np.ndarray, bin_width: float = 0.5, top: float = 16.0
) -> ReliabilityCurve:
    """The reliability curve of ``expected`` (the network's expected class per cell) against
    ``true`` (the label's class per cell), any equal shapes; non-finite pairs are left out."""
    edges = np.arange(0.0, top + bin_width, bin_width)
    cells, mean_e, mean_t, full = binned_means(expected, true, edges)
    kept = np.flatnonzero(full)
    return ReliabilityCurve(mean_e, mean_t, cells, np.append(edges[kept], edges[kept[-1] + 1]))


def _validation_maps(
    planner: CnnPlanner, dataset_dir: str | Path, patches: int | None, split: str
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Batches of ``split``'s rows (every foot of its first ``patches`` patches; all by default):
    the planner's cost maps by rule ``"feasible_expectation"`` (whatever its own rule, restored
    after) and the labels' fractional class maps, ``(B, 40, 40)`` each."""
    data = Dataset(dataset_dir)
    rows = data.rows(split)
    if patches is not None:
        per_patch = len(data.metadata["feet"]["train"])  # a patch's rows are consecutive
        rows = rows[: patches * per_patch]
    if not len(rows):
        raise ValueError(f"{dataset_dir} has no {split!r} rows to calibrate on")
    rule, calibration = planner.cost_rule, planner.calibration
    planner.cost_rule, planner.calibration = "feasible_expectation", None
    try:
        for start in range(0, len(rows), 256):
            x, f, labels = data.gather(rows[start : start + 256])
            # the dataset stores feet as float32 (2.4 -> 2.4000001): back to their decimals
            feet = [FootShape(round(float(cp), 6), round(float(cr), 6)) for cp, cr in f]
            costs = planner.cost_maps(x.astype(np.float32), feet)
            yield costs, planner.table.fractional_classes(level_costs(labels))
    finally:
        planner.cost_rule, planner.calibration = rule, calibration


def validation_pairs(
    planner: CnnPlanner, dataset_dir: str | Path, patches: int | None = None, split: str = "val"
) -> tuple[np.ndarray, np.ndarray]:
    """The network's feasible expectation (the planner's cost map by rule
    ``"feasible_expectation"``, whatever its own rule) and the label's fractional class of every
    cell of ``split``'s rows (every foot of its first ``patches`` patches; all by default)
    where both are finite: the planner deems the cell feasible and the label is feasible. 1-D
    arrays, one entry per such cell."""
    expected, true = [], []
    for e, t in _validation_maps(planner, dataset_dir, patches, split):
        keep = np.isfinite(e) & np.isfinite(t)
        expected.append(e[keep]), true.append(t[keep])
    return np.concatenate(expected), np.concatenate(true)


def fit_calibration(
    planner, dataset_dir: str | Path, patches: int | None = None
) -> tuple[MonotoneMap, ReliabilityCurve]:
    """The ``"calibrated"`` rule's map fit on the validation split (the first ``patches``; all
    by default), and the reliability curve it was fit from."""
    expected, true = validation_pairs(planner, dataset_dir, patches)
    return MonotoneMap.fit(expected, true), reliability_curve(expected, true)


def fit_contrast_stretch(
    planner: CnnPlanner,
    dataset_dir: str | Path,
    patches: int | None = None,
    radius: float = 0.10,
    split: str = "val",
) -> MonotoneMap:
    """The stretch ``e -> e / s`` with ``s`` the median over ``split``'s rows (every foot of the
    first ``patches`` patches) of the CNN's spread over the labels' within ``radius`` of the LF
    nominal (:func:`replicate.contrast.map_contrast`, the labels' fractional class index the
    oracle's cost): a cost map with the labels' contrast where eq. 1 chooses, so that
    ``alpha_d`` weighs the distance against the spread it was stated for. A linear map fit on
    validation only (kind ``"contrast"``); it changes no ranking, only the trade-off with the
    distance term, as ``alpha_d s`` would."""
    nominal = nominal_cell((planner.patch_cells, planner.patch_cells), "LF", planner.resolution)
    key = f"spread_ratio_{round(radius * 100):d}cm"
    ratios = [
        map_contrast(cost, true, nominal, planner.resolution, planner.smoothing, (radius,))[key]
        for costs, truth in _validation_maps(planner, dataset_dir, patches, split)
        for cost, true in zip(costs, truth, strict=True)
    ]
    ratios = np.asarray(ratios)
    ratios = ratios[np.isfinite(ratios) & (ratios > 0)]
    if not ratios.size:
        raise ValueError("no validation map has a spread to fit the stretch on")
    return MonotoneMap.stretch(1.0 / float(np.median(ratios)), cells=int(ratios.size))


def calibrate_checkpoint(
    checkpoint: str | Path,
    dataset_dir: str | Path,
    patches: int | None = None,
    target: str = "isotonic",
) -> MonotoneMap:
    """Fit the calibration of a ``best.pt`` on its dataset's validation split (``target``: the
    isotonic map onto the mean true class, :func:`fit_calibration`, or the contrast stretch,
    :func:`fit_contrast_stretch`) and write it into the checkpoint (``"calibration"``,
    atomically; the weights and their SHA-256 unchanged), so that every planner built from it,
    and its ONNX export, carries the ``"calibrated"`` rule."""
    if target not in CALIBRATION_TARGETS:
        raise ValueError(f"unknown calibration target {target!r}; targets: {CALIBRATION_TARGETS}")
    planner = CnnPlanner.from_checkpoint(checkpoint, backend="eager")
    if target == "isotonic":
        mapping, _ = fit_calibration(planner, dataset_dir, patches)
    else:
        mapping = fit_contrast_stretch(planner, dataset_dir, patches)
    payload = load_checkpoint(checkpoint)
    payload["calibration"] = mapping.as_dict()
    save_checkpoint(Path(checkpoint), payload)
    return mapping
