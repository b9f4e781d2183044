"""Class rebalancing of the quantised labels (paper Sec. IV-B, Algorithm 1, eqs. 10 and 12).

The labels have 255 feasible levels (0..254) and one infeasible level (255). Algorithm 1 merges
consecutive feasible levels into classes of near-equal counts; the infeasible level stays alone as
the last class. We run the greedy walk of Algorithm 1 with the goal recomputed after each class
(``n_goal = remaining count / remaining classes``), which always ends with exactly the requested
number of classes, none empty (the paper's listing leaves its class counter unincremented).

Each class has an interval of levels, a representative level (its midpoint) and a representative
cost (the midpoint mapped back through the dataset's quantisation range) used for planning.

- SEI (eq. 10): ``-sum_i p_i log p_i / log N``, 1 for a uniform histogram, 0 for one class.
- Weights (eq. 12, in the ENet form of the authors' code): ``w_j = 1 / ln(w_c + p_j)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

INFEASIBLE_LEVEL = 255
FEASIBLE_LEVELS = 255


def sei(counts: np.ndarray) -> float:
    """Shannon evenness index (eq. 10) of a histogram over ``N = len(counts)`` classes."""
    counts = np.asarray(counts, dtype=np.float64)
    if counts.ndim != 1 or counts.size == 0 or (counts < 0).any():
        raise ValueError("counts must be a non-empty 1-D array of non-negative counts")
    total = counts.sum()
    if counts.size == 1 or total == 0:
        return 0.0
    p = counts[counts > 0] / total
    return float(-(p * np.log(p)).sum() / math.log(counts.size))


def class_weights(class_counts: np.ndarray, w_c: float = 1.1) -> np.ndarray:
    """Eq. 12 in the ENet form: ``w_j = 1 / ln(w_c + p_j)``, ``p_j`` the class frequency."""
    if not w_c > 1.0:
        raise ValueError(f"w_c must be > 1 so that every weight is positive, got {w_c}")
    counts = np.asarray(class_counts, dtype=np.float64)
    p = counts / max(counts.sum(), 1.0)
    return 1.0 / np.log(w_c + p)


@dataclass(frozen=True)
class ClassTable:
    """Classes of label levels: class ``k < n - 1`` covers levels ``[lower[k], upper[k]]``; the
    last class is the infeasible level 255."""

    lower: np.ndarray  # (n,) first level of each class
    upper: np.ndarray  # (n,) last level of each class
    cost_range: tuple[float, float]  # quantisation range of the labels: level 0 -> lo, 254 -> hi

    @property
    def n_classes(self) -> int:
        return len(self.lower)

    @property
    def widths(self) -> np.ndarray:
        return self.upper - self.lower + 1

    @property
    def representative_levels(self) -> np.ndarray:
        """Midpoint level of each class (255 for the infeasible class)."""
        return (self.lower + self.upper) / 2.0

    @property
    def representative_costs(self) -> np.ndarray:
        """The cost of each class's midpoint; ``inf`` for the infeasible class."""
        lo, hi = self.cost_range
        costs = lo + self.representative_levels / (FEASIBLE_LEVELS - 1) * (hi - lo)
        costs[-1] = np.inf
        return costs

    @property
    def lookup(self) -> np.ndarray:
        """``(256,)`` uint8: the class of every label level."""
        table = np.empty(256, dtype=np.uint8)
        for k, (a, b) in enumerate(zip(self.lower, self.upper, strict=True)):
            table[a : b + 1] = k
        return table

    def to_classes(self, labels: np.ndarray) -> np.ndarray:
        """Class indices of label levels (any shape), uint8."""
        return self.lookup[np.asarray(labels, dtype=np.uint8)]

    def class_counts(self, level_counts: np.ndarray) -> np.ndarray:
        """Per-class counts from a 256-level histogram."""
        return np.bincount(self.lookup, weights=level_counts, minlength=self.n_classes).astype(
            np.int64
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "cost_range": list(self.cost_range),
            "representative_levels": self.representative_levels.tolist(),
            "representative_costs": [
                float(c) if math.isfinite(c) else None for c in self.representative_costs
            ],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ClassTable:
        table = cls(
            lower=np.array(data["lower"], dtype=np.int64),
            upper=np.array(data["upper"], dtype=np.int64),
            cost_range=tuple(data["cost_range"]),
        )
        table.check()
        return table

    def check(self) -> None:
        """Intervals cover 0..254 in order without overlap; the last class is level 255 alone."""
        lower, upper = self.lower, self.upper
        ok = (
            lower.shape == upper.shape
            and len(lower) >= 2
            and lower[0] == 0
            and upper[-2] == FEASIBLE_LEVELS - 1
            and lower[-1] == upper[-1] == INFEASIBLE_LEVEL
            and np.all(upper >= lower)
            and np.all(lower[1:-1] == upper[:-2] + 1)
        )
        if not ok:
            raise ValueError(f"not a valid class table: lower={lower}, upper={upper}")


def merge_levels(
    level_counts: np.ndarray, n_classes: int = 17, cost_range: tuple[float, float] = (0.0, 1.0)
) -> ClassTable:
    """Algorithm 1: merge the 255 feasible levels into ``n_classes - 1`` classes of near-equal
    counts; the infeasible level 255 is the last class.

    Parameters
    ----------
    level_counts : ndarray, shape (256,)
        Histogram of the label levels.
    n_classes : int
        Classes in all, the infeasible one included.
    cost_range : tuple
        The labels' quantisation range, for the representative costs.
    """
    counts = np.asarray(level_counts, dtype=np.float64)
    if counts.shape != (256,):
        raise ValueError(f"level_counts must have shape (256,), got {counts.shape}")
    feasible = counts[:FEASIBLE_LEVELS]
    n_feasible = n_classes - 1
    if not 1 <= n_feasible <= np.count_nonzero(feasible):
        raise ValueError(
            f"cannot make {n_feasible} feasible classes from "
            f"{np.count_nonzero(feasible)} non-empty levels"
        )
    lower, upper = [], []
    start, acc = 0, 0.0
    remaining = feasible.sum()
    nonzero_after = np.cumsum(feasible[::-1] > 0)[::-1]  # non-empty levels at or after b
    for b in range(FEASIBLE_LEVELS):
        acc += feasible[b]
        left = n_feasible - len(lower)  # classes still to close, this one included
        if left == 1:
            continue  # the last class takes every remaining level
        goal = remaining / left
        rest = nonzero_after[b + 1] if b + 1 < FEASIBLE_LEVELS else 0
        must_close = rest == left - 1  # keep one non-empty level per class still to come
        if acc > 0 and (acc >= goal or must_close):
            lower.append(start)
            upper.append(b)
            remaining -= acc
            start, acc = b + 1, 0.0
    lower.append(start)
    upper.append(FEASIBLE_LEVELS - 1)
    lower.append(INFEASIBLE_LEVEL)
    upper.append(INFEASIBLE_LEVEL)
    table = ClassTable(np.array(lower), np.array(upper), tuple(map(float, cost_range)))
    table.check()
    return table
