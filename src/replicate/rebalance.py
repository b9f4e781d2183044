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
from pathlib import Path
from typing import Any

import numpy as np

from replicate.labels import FEASIBLE_LEVELS, INFEASIBLE, LEVELS, MAX_LEVEL, infeasible_share
from replicate.shards import Dataset
from replicate.storage import atomic_write_json, read_json

__all__ = [
    "CLASSES_FILE",
    "DEFAULT_CLASS_LOWER",
    "ClassTable",
    "Rebalancing",
    "adopt_classes",
    "class_weights",
    "default_class_table",
    "merge_levels",
    "read_classes",
    "rebalance_dataset",
    "sei",
]

CLASSES_FILE = "classes.json"  # the class table and weights, beside the dataset's metadata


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
        costs = lo + self.representative_levels / MAX_LEVEL * (hi - lo)
        costs[-1] = np.inf
        return costs

    @property
    def lookup(self) -> np.ndarray:
        """``(256,)`` uint8: the class of every label level."""
        table = np.empty(LEVELS, dtype=np.uint8)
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

    def fractional_classes(self, levels: np.ndarray) -> np.ndarray:
        """The fractional class index of label-scale costs (eq. 9 on the class index): a level
        ``s`` in class ``k``'s bin, ``[lower_k - 1/2, upper_k + 1/2]`` (the levels that round
        into it), maps linearly onto ``[k - 1/2, k + 1/2]``, so each class's representative level
        is exactly ``k``, the index a network sure of class ``k`` reports; continuous and
        increasing over 0..254; ``inf`` (infeasible) stays ``inf``. The oracle and the CNN
        planner thereby share one scale, on which ``alpha_d`` is in classes per metre."""
        levels = np.asarray(levels, dtype=np.float64)
        feasible = self.n_classes - 1
        knots = np.concatenate([[self.lower[0] - 0.5], self.upper[:feasible] + 0.5])
        index = np.arange(feasible + 1) - 0.5
        finite = np.isfinite(levels)
        classes = np.interp(np.where(finite, levels, 0.0), knots, index)
        return np.where(finite, classes, np.inf)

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
            and upper[-2] == MAX_LEVEL
            and lower[-1] == upper[-1] == INFEASIBLE
            and np.all(upper >= lower)
            and np.all(lower[1:-1] == upper[:-2] + 1)
        )
        if not ok:
            raise ValueError(f"not a valid class table: lower={lower}, upper={upper}")


#: The class boundaries (first level of each class) of the ``default`` profile's dataset
#: (``figures/default/03_rebalancing.json``, ``class_lower``; a test keeps them equal): the table
#: of an exact oracle built without a dataset or checkpoint (:func:`default_class_table`).
DEFAULT_CLASS_LOWER = (0, 8, 10, 12, 14, 16, 18, 20, 23, 27, 32, 38, 45, 54, 71, 102, 255)


def default_class_table(cost_range: tuple[float, float] = (0.0, 5.0)) -> ClassTable:
    """:data:`DEFAULT_CLASS_LOWER` as a table over ``cost_range`` (the labels' quantisation)."""
    lower = np.array(DEFAULT_CLASS_LOWER, dtype=np.int64)
    upper = np.append(lower[1:-1] - 1, [MAX_LEVEL, INFEASIBLE])
    table = ClassTable(lower, upper, (float(cost_range[0]), float(cost_range[1])))
    table.check()
    return table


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
    if counts.shape != (LEVELS,):
        raise ValueError(f"level_counts must have shape ({LEVELS},), got {counts.shape}")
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
    upper.append(MAX_LEVEL)
    lower.append(INFEASIBLE)
    upper.append(INFEASIBLE)
    table = ClassTable(np.array(lower), np.array(upper), tuple(map(float, cost_range)))
    table.check()
    return table


@dataclass(frozen=True)
class Rebalancing:
    """Algorithm 1 and eq. 12 applied to a dataset's training split."""

    level_counts: np.ndarray  # (256,) label histogram of the training split
    table: ClassTable
    class_counts: np.ndarray  # (n_classes,)
    weights: np.ndarray  # (n_classes,) eq. 12
    w_c: float
    dataset_config_key: str

    def classes(self) -> dict[str, Any]:
        """The content of ``classes.json``: the table, the weights and the dataset's key."""
        return {
            **self.table.as_dict(),
            "weights": self.weights.tolist(),
            "class_counts": self.class_counts.tolist(),
            "w_c": self.w_c,
            "dataset_config_key": self.dataset_config_key,
        }

    def summary(self) -> dict[str, Any]:
        """Table I's numbers (SEI before and after, bin width) and the classes."""
        feasible_levels = self.level_counts[:FEASIBLE_LEVELS]
        return {
            "raw_classes": LEVELS,
            "raw_sei": sei(self.level_counts),
            "classes": self.table.n_classes,
            "sei": sei(self.class_counts),
            "mean_bin_width": float(self.table.widths.mean()),
            "raw_sei_feasible": sei(feasible_levels),
            "sei_feasible": sei(self.class_counts[:-1]),
            "infeasible_fraction": infeasible_share(self.level_counts),
            "class_lower": self.table.lower.tolist(),
            "class_upper": self.table.upper.tolist(),
            "weights": self.weights.tolist(),
            "w_c": self.w_c,
        }


def rebalance_dataset(
    dataset_dir: str | Path, n_classes: int = 17, w_c: float = 1.1
) -> Rebalancing:
    """Merge a dataset's levels into ``n_classes`` classes (Algorithm 1) on its training split,
    weight them (eq. 12) and write ``classes.json`` beside its metadata (atomically)."""

    dataset_dir = Path(dataset_dir)
    data = Dataset(dataset_dir)
    levels = data.label_histogram("train")
    table = merge_levels(levels, n_classes, data.label_spec.cost_range)
    counts = table.class_counts(levels)
    result = Rebalancing(
        levels, table, counts, class_weights(counts, w_c), w_c, data.metadata["config_key"]
    )
    atomic_write_json(dataset_dir / CLASSES_FILE, result.classes())
    return result


def adopt_classes(dataset_dir: str | Path, source_dir: str | Path) -> Path:
    """Give a dataset another dataset's class table and weights (its ``classes.json``, stamped
    with this dataset's key), so that networks trained on the two predict one set of classes:
    issue 38's wider terrain families are labelled on the paper's scale (``synthesize(...,
    spec=...)``) and classed by the paper's table. Raises when the two label specs differ."""

    dataset_dir, source_dir = Path(dataset_dir), Path(source_dir)
    data, source = Dataset(dataset_dir), Dataset(source_dir)
    if data.label_spec.as_dict() != source.label_spec.as_dict():
        raise ValueError(f"{dataset_dir} and {source_dir} have other label specs: classes differ")
    classes = read_json(source_dir / CLASSES_FILE)
    if classes.get("dataset_config_key") != source.metadata["config_key"]:
        raise ValueError(f"{source_dir / CLASSES_FILE} belongs to another dataset")
    classes["dataset_config_key"] = data.metadata["config_key"]
    classes["adopted_from"] = source.metadata["config_key"]
    return atomic_write_json(dataset_dir / CLASSES_FILE, classes)


def read_classes(dataset_dir: str | Path, dataset_config_key: str) -> tuple[ClassTable, np.ndarray]:
    """The class table and weights of ``classes.json``; ``ValueError`` when it belongs to another
    dataset (rerun the rebalancing, notebook 03)."""

    path = Path(dataset_dir) / CLASSES_FILE
    classes = read_json(path)
    if classes.get("dataset_config_key") != dataset_config_key:
        raise ValueError(f"{path} belongs to another dataset: rerun notebook 03")
    return ClassTable.from_dict(classes), np.asarray(classes["weights"], dtype=np.float64)
