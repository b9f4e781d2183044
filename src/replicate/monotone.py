"""A monotone map of the CNN's expected class onto the mean true class: the cost rule
``"calibrated"`` of :class:`replicate.planner.CnnPlanner` (issue 38; fit by
:mod:`replicate.calibration`, carried in the checkpoint and the ONNX metadata, docs/onnx.md).

Isotonic regression by pool adjacent violators over fine bins of the expected class, weighted by
their cells; the map is piecewise linear through the pooled bins' knots, constant beyond the end
knots, and leaves ``inf`` (infeasible) as it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["BIN_WIDTH", "MAP_KINDS", "MonotoneMap", "binned_means", "isotonic_fit"]

#: What a map can be fit to (:attr:`MonotoneMap.kind`).
MAP_KINDS = ("isotonic", "contrast")

#: [classes] the bins the isotonic fit pools (fine enough that the map's knots do not coarsen
#: the cost: 0.05 of a class is under a cm of eq. 2's distance at alpha_d = 35 / m).
BIN_WIDTH = 0.05


def binned_means(expected: np.ndarray, true: np.ndarray, edges: np.ndarray):
    """Per bin of ``edges``: cells, mean expected, mean true (empty bins dropped)."""
    expected, true = np.asarray(expected, np.float64), np.asarray(true, np.float64)
    if expected.shape != true.shape:
        raise ValueError(f"expected {expected.shape} and true {true.shape} differ in shape")
    keep = np.isfinite(expected) & np.isfinite(true)
    expected, true = expected[keep], true[keep]
    if not expected.size:
        raise ValueError("no cell with a finite expected and true class to calibrate on")
    which = np.clip(np.searchsorted(edges, expected, side="right") - 1, 0, len(edges) - 2)
    cells = np.bincount(which, minlength=len(edges) - 1).astype(np.float64)
    sum_e = np.bincount(which, weights=expected, minlength=len(edges) - 1)
    sum_t = np.bincount(which, weights=true, minlength=len(edges) - 1)
    full = cells > 0
    return cells[full], sum_e[full] / cells[full], sum_t[full] / cells[full], full


def isotonic_fit(y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The non-decreasing sequence nearest ``y`` in ``w``-weighted least squares (pool adjacent
    violators); ``y`` and ``w`` of one length, ``w > 0``."""
    y, w = np.asarray(y, np.float64), np.asarray(w, np.float64)
    if y.shape != w.shape or y.ndim != 1 or not np.all(w > 0):
        raise ValueError("isotonic_fit takes 1-D y and positive weights w of one length")
    value, weight, size = [], [], []
    for yi, wi in zip(y, w, strict=True):  # over bins (a few hundred), not cells
        value.append(yi), weight.append(wi), size.append(1)
        while len(value) > 1 and value[-2] > value[-1]:
            v, ww, s = value.pop(), weight.pop(), size.pop()
            total = weight[-1] + ww
            value[-1] = (value[-1] * weight[-1] + v * ww) / total
            weight[-1], size[-1] = total, size[-1] + s
    return np.repeat(value, size)


@dataclass(frozen=True)
class MonotoneMap:
    """A non-decreasing piecewise-linear map of the expected class onto the mean true class,
    through ``knots`` ``(x, y)``; constant beyond the end knots; ``inf`` stays ``inf``."""

    x: np.ndarray  # (K,) increasing [classes]
    y: np.ndarray  # (K,) non-decreasing [classes]
    cells: int = 0  # cells it was fit on
    # what it was fit to: "isotonic" (the mean true class, MonotoneMap.fit) or "contrast" (a
    # stretch giving the labels' spread near the nominal, replicate.calibration)
    kind: str = "isotonic"

    def __post_init__(self) -> None:
        x, y = np.asarray(self.x, np.float64), np.asarray(self.y, np.float64)
        if x.ndim != 1 or x.shape != y.shape or x.size < 2:
            raise ValueError("a MonotoneMap needs at least two (x, y) knots of one length")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ValueError("a MonotoneMap's knots must be finite")
        if np.any(np.diff(x) <= 0) or np.any(np.diff(y) < 0):
            raise ValueError("a MonotoneMap's x must increase and its y must not decrease")
        if self.kind not in MAP_KINDS:
            raise ValueError(f"unknown MonotoneMap kind {self.kind!r}; kinds are {MAP_KINDS}")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)

    @classmethod
    def fit(
        cls, expected: np.ndarray, true: np.ndarray, bin_width: float = BIN_WIDTH, top: float = 16.0
    ) -> MonotoneMap:
        """Isotonic regression of ``true`` on ``expected`` over bins of ``bin_width``: knots at
        each bin's mean expected class, valued by the pooled mean true class."""
        edges = np.arange(0.0, top + bin_width, bin_width)
        cells, mean_e, mean_t, _ = binned_means(expected, true, edges)
        if cells.size < 2:
            raise ValueError("the cells to calibrate on fill fewer than two bins")
        return cls(mean_e, isotonic_fit(mean_t, cells), int(cells.sum()))

    def __call__(self, expected: np.ndarray) -> np.ndarray:
        expected = np.asarray(expected, np.float64)
        finite = np.isfinite(expected)
        mapped = np.interp(np.where(finite, expected, 0.0), self.x, self.y)
        return np.where(finite, mapped, expected)

    def slope(self, lo: float, hi: float) -> float:
        """The map's mean slope between two expected classes: above 1 where it stretches the
        network's cost (more contrast), below 1 where it compresses it."""
        return float((self(np.array(hi)) - self(np.array(lo))) / (hi - lo))

    @classmethod
    def stretch(cls, factor: float, top: float = 16.0, cells: int = 0) -> MonotoneMap:
        """The linear map ``e -> factor e`` over ``[0, top]`` (kind ``"contrast"``)."""
        if not (np.isfinite(factor) and factor > 0):
            raise ValueError(f"a stretch needs a finite positive factor, got {factor!r}")
        return cls(np.array([0.0, top]), np.array([0.0, factor * top]), cells, "contrast")

    def as_dict(self) -> dict[str, Any]:
        return {"x": self.x.tolist(), "y": self.y.tolist(), "cells": self.cells, "kind": self.kind}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MonotoneMap:
        try:
            return cls(
                np.asarray(data["x"]),
                np.asarray(data["y"]),
                int(data.get("cells", 0)),
                str(data.get("kind", "isotonic")),
            )
        except (KeyError, TypeError) as err:
            raise ValueError(f"not a MonotoneMap's dict ({err}): {str(data)[:80]}") from None
