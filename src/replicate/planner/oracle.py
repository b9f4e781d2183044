"""The exact analytic planner the network approximates (paper eq. 9 on the label scale, through
eq. 1's selection on the fractional class index)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from replicate.cost import ALPHA_D, SMOOTHING
from replicate.foot import FootShape
from replicate.labels import LabelSpec
from replicate.planner.common import _Planner
from replicate.rebalance import ClassTable, default_class_table

__all__ = ["OraclePlanner"]


class OraclePlanner(_Planner):
    """The exact analytic planner: ``J_CNN`` (eq. 9) of a :class:`~replicate.labels.LabelSpec`
    on the label scale (0..254, not rounded; :meth:`level_map`), mapped to the fractional class
    index of ``table`` (:meth:`~replicate.rebalance.ClassTable.fractional_classes`), through the
    same selection as the network. ``table`` defaults to the ``default`` profile's class
    boundaries over the spec's cost range (:func:`~replicate.rebalance.default_class_table`);
    :meth:`from_checkpoint` takes the network's own."""

    def __init__(
        self,
        spec: LabelSpec | None = None,
        resolution: float = 0.02,
        alpha_d: float = ALPHA_D,
        smoothing: int = SMOOTHING,
        table: ClassTable | None = None,
    ) -> None:
        if spec is not None and not isinstance(spec, LabelSpec):
            raise TypeError(f"spec must be a LabelSpec, got {type(spec).__name__}")
        if table is not None and not isinstance(table, ClassTable):
            raise TypeError(f"table must be a ClassTable, got {type(table).__name__}")
        self.spec = spec or LabelSpec()
        self.table = table or default_class_table(self.spec.cost_range)
        self._set_selection(resolution, alpha_d, smoothing)

    @classmethod
    def from_checkpoint(cls, path: str | Path, **selection) -> OraclePlanner:
        """The oracle of a trained network: the label spec its dataset used (eq. 9's weights,
        normalisers, quantisation range, margin scale) and its class table, so that it is
        exactly what it learnt, on the scale the network reports."""
        from replicate.checkpoint import load_checkpoint

        ckpt = load_checkpoint(path)
        selection.setdefault("table", ClassTable.from_dict(ckpt["class_table"]))
        return cls(LabelSpec.from_dict(ckpt["label_spec"]), **selection)

    def level_map(self, elevation: np.ndarray, foot: FootShape) -> np.ndarray:
        """``J_CNN`` (eq. 9) on the label scale 0..254, not rounded; ``inf`` = infeasible."""
        (joint,) = self.spec.joint_costs(elevation, [foot], "LF", self.resolution)
        return self.spec.scale(joint)

    def cost_map(self, elevation: np.ndarray, foot: FootShape) -> np.ndarray:
        return self.table.fractional_classes(self.level_map(elevation, foot))
