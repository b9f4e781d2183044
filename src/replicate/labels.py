"""The network's labels: ``J_CNN = a_K J_K + a_e J_e`` (paper eq. 9) on the 256-level label scale.

One home for the label scale and for the cost the labels quantise:

- The scale: levels ``0 .. 254`` are feasible, linear over the cost range ``[J_lo, J_hi]``
  (:data:`MAX_LEVEL` = 254 at ``J_hi`` and above); level :data:`INFEASIBLE` = 255 marks a cell
  where ``J_CNN`` is infinite (outside the workspace, a collision, missing data).
- :class:`LabelSpec`: everything that turns a hip-centred map into labels: eq. 6's normalisers,
  the quantisation range, eq. 9's weights ``a_K``, ``a_e`` and the margin scale of ``J_K``. The
  dataset writes it into its ``metadata.json`` (``label_spec``) and training copies it into every
  checkpoint under the same key, so the exact oracle of a network is built from what the network
  learnt (:meth:`replicate.planner.OraclePlanner.from_spec`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from replicate.cost import CostNormalisers, CostWeights, cost_from_fit, fit_terrain
from replicate.foot import FLAT, FootShape
from replicate.kinematics import kinematic_cost
from replicate.kinematics.cost import MARGIN_SCALE

__all__ = [
    "FEASIBLE_LEVELS",
    "INFEASIBLE",
    "LEVELS",
    "MAX_LEVEL",
    "LabelSpec",
    "infeasible_share",
    "level_costs",
    "quantise",
    "scale",
]

FEASIBLE_LEVELS = 255  # levels 0..254 are feasible
MAX_LEVEL = FEASIBLE_LEVELS - 1  # the level of J_hi (and of every cost above it)
INFEASIBLE = 255  # the label of an infeasible cell
LEVELS = FEASIBLE_LEVELS + 1  # every label value, 0..255 (histogram length)


@dataclass(frozen=True)
class LabelSpec:
    """What maps a hip-centred elevation map to its labels (eq. 9 and its quantisation)."""

    normalisers: CostNormalisers = field(default_factory=CostNormalisers)  # eq. 6's ranges
    cost_range: tuple[float, float] = (0.0, 5.0)  # [J_lo, J_hi] -> levels 0 and 254
    alpha_k: float = 1.0  # a_K of eq. 9
    alpha_e: float = 1.0  # a_e of eq. 9
    margin_scale: float = MARGIN_SCALE  # [m] of J_K = exp(-K_M / margin_scale)

    def __post_init__(self) -> None:
        lo, hi = self.cost_range
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"cost_range must be finite with J_lo < J_hi, got {self.cost_range}")
        for name in ("alpha_k", "alpha_e"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        if not math.isfinite(self.margin_scale) or self.margin_scale <= 0:
            raise ValueError(f"margin_scale must be a positive length, got {self.margin_scale!r}")

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-able values (the form saved in metadata and checkpoints)."""
        d = asdict(self)
        d["cost_range"] = list(self.cost_range)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LabelSpec:
        return cls(
            normalisers=CostNormalisers(**data["normalisers"]),
            cost_range=(float(data["cost_range"][0]), float(data["cost_range"][1])),
            alpha_k=float(data["alpha_k"]),
            alpha_e=float(data["alpha_e"]),
            margin_scale=float(data["margin_scale"]),
        )

    def joint_costs(
        self,
        patch: np.ndarray,
        feet: Sequence[FootShape],
        leg: str = "LF",
        resolution: float = 0.02,
    ) -> list[np.ndarray]:
        """``J_CNN = a_K J_K + a_e J_e`` (eq. 9) of one map for each foot; ``inf`` = infeasible.

        ``J_K`` does not depend on the foot and the terrain fit only on its footprint: each is
        computed once (per footprint), the fit over each foot's own ``length x width``.
        """

        j_k = kinematic_cost(patch, leg, resolution, self.margin_scale)
        fits = {}
        for foot in feet:
            footprint = (foot.length, foot.width)
            if footprint not in fits:
                shape = FLAT if footprint == (FLAT.length, FLAT.width) else foot
                fits[footprint] = fit_terrain(patch, shape, resolution)
        return [
            self.alpha_k * j_k
            + self.alpha_e
            * cost_from_fit(fits[foot.length, foot.width], foot, CostWeights(), self.normalisers)
            for foot in feet
        ]

    def scale(self, cost: np.ndarray) -> np.ndarray:
        """Costs on the label scale, not rounded: ``254 clip((J - J_lo) / (J_hi - J_lo), 0, 1)``,
        ``inf`` where ``cost`` is inf or NaN (the exact oracle's cost map)."""
        return scale(cost, self.cost_range)

    def quantise(self, cost: np.ndarray) -> np.ndarray:
        """Labels (uint8): :meth:`scale` rounded, :data:`INFEASIBLE` where infeasible."""
        return quantise(cost, self.cost_range)

    def label(
        self,
        patch: np.ndarray,
        feet: Sequence[FootShape],
        leg: str = "LF",
        resolution: float = 0.02,
    ) -> np.ndarray:
        """Labels ``(len(feet), sx, sy)`` uint8 of one map (heights computed in float32)."""
        costs = self.joint_costs(np.asarray(patch, dtype=np.float32), feet, leg, resolution)
        return np.stack([self.quantise(c) for c in costs])


def scale(cost: np.ndarray, cost_range: tuple[float, float]) -> np.ndarray:
    """Costs on the label scale 0..254 (float, clipped), ``inf`` where ``cost`` is inf or NaN."""
    lo, hi = cost_range
    cost = np.asarray(cost, dtype=np.float64)
    finite = np.isfinite(cost)
    scaled = np.clip((np.where(finite, cost, lo) - lo) / (hi - lo), 0.0, 1.0) * MAX_LEVEL
    return np.where(finite, scaled, np.inf)


def quantise(cost: np.ndarray, cost_range: tuple[float, float]) -> np.ndarray:
    """Levels 0..254 linear over ``cost_range`` (clipped), 255 where ``cost`` is inf or NaN:
    :func:`scale` rounded."""
    scaled = scale(cost, cost_range)
    finite = np.isfinite(scaled)
    levels = np.full(scaled.shape, INFEASIBLE, dtype=np.uint8)
    levels[finite] = np.rint(scaled[finite])
    return levels


def level_costs(labels: np.ndarray) -> np.ndarray:
    """Labels as costs on the label scale: levels 0..254 as floats, ``inf`` for 255."""
    levels = np.asarray(labels).astype(np.float64)
    levels[np.asarray(labels) == INFEASIBLE] = np.inf
    return levels


def infeasible_share(level_counts: np.ndarray) -> float:
    """The share of infeasible cells in a histogram of label values ``(256,)``."""
    counts = np.asarray(level_counts)
    return float(counts[INFEASIBLE] / max(counts.sum(), 1))
