"""What a walk plans with and what a step's plan decided: the planners by name
(:func:`make_planner`, the package's default backends) and :class:`StepPlan`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from replicate.cost import ALPHA_D
from replicate.planner import BaselinePlanner, CnnPlanner, OraclePlanner
from replicate.sim.mapping import Patch

__all__ = ["StepPlan", "make_planner"]


def make_planner(name: str, checkpoint: str | Path | None, alpha_d: float = ALPHA_D):
    """A planner by name; the oracle uses the checkpoint's dataset calibration when given.
    ``alpha_d`` [classes per metre] weighs eq. 2's distance term of the CNN and the oracle (the
    baseline's spiral search has no such term). The CNN planner is the package's default,
    ONNX Runtime (:meth:`~replicate.planner.CnnPlanner.from_checkpoint`)."""
    if name == "cnn":
        return CnnPlanner.from_checkpoint(checkpoint, alpha_d=alpha_d)
    if name == "oracle":
        if checkpoint:
            return OraclePlanner.from_checkpoint(checkpoint, alpha_d=alpha_d)
        return OraclePlanner(alpha_d=alpha_d)
    return BaselinePlanner()


@dataclass(frozen=True)
class StepPlan:
    """What a step's plan decided (:meth:`_Walker._plan`): the planner's choice, the foothold in
    the world [m] (the patch's median height under a fallback on a missing cell), the hip it was
    planned from [m], its cost (the exact oracle's eq. 1 total at the chosen cell, on the
    planner's map), the patch and its share of unmapped cells, and the plan's timing [ms]:
    ``map_ms``, ``planning_ms``, ``network_ms``."""

    choice: Any
    foothold: np.ndarray
    hip: np.ndarray
    cost: float
    patch: Patch
    patch_missing: float
    timing: dict[str, float]
