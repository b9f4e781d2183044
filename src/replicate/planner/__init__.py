"""Foothold planners with one interface: the paper's CNN planner, the exact analytic oracle it
approximates, and the point-contact baseline it is compared against (paper Sec. III, IV-A, VI).

``plan(elevation, nominal, foot, leg="LF") -> FootholdChoice`` for a hip-centred map (heights
relative to the hip, NaN = missing), the nominal foothold's cell ``(i, j)`` and a foot. Legs other
than LF are planned on the mirrored map (right legs flip y, hind legs x; docs/conventions.md) and
the choice is mirrored back, for all three planners alike.

Every planner with eq. 1's selection hands it a cost map on one scale, the fractional class
index of the dataset's class table (issue 25, docs/deviations.md row 24):

- :class:`CnnPlanner`: class probabilities -> the expected class index (:func:`expected_classes`,
  rule ``cost_rule``) -> eq. 1's objective of :func:`replicate.cost.foothold_total` (5 x 5 moving
  average, + ``a_d |p - p_n|`` with a_d = 35 classes per metre added to the class index) ->
  argmin over feasible cells (the most likely class is not the infeasible one, the height lies in
  the trained range).
- :class:`OraclePlanner`: the same pipeline on the exact ``J_CNN = a_K J_K + a_e J_e`` of
  :class:`replicate.labels.LabelSpec` (the dataset's), on the label scale, not rounded
  (:meth:`OraclePlanner.level_map`), mapped to the fractional class index by linear interpolation
  inside its bin of the class table (:meth:`replicate.rebalance.ClassTable.fractional_classes`).
- :class:`BaselinePlanner`: the point-contact planner of docs/design.md (free_gait / traversability
  estimation): smoothing, PCA normals, slope and roughness score, spiral search for the first disc
  wholly traversable; it ignores the foot shape, as the paper's baseline does.

One module each: :mod:`~replicate.planner.common` (the answer, the cost rules, ``plan()``),
:mod:`~replicate.planner.oracle`, :mod:`~replicate.planner.cnn` (the network on PyTorch or,
:class:`OnnxPlanner`, on ONNX Runtime without PyTorch), :mod:`~replicate.planner.baseline` and
:mod:`~replicate.planner.loading` (:func:`load_planner`); how the network runs lives below them in
:mod:`replicate.backends`. Importing this package does not import PyTorch.
"""

from replicate.planner.baseline import BaselineConfig, BaselinePlanner, smallest_eigenvector
from replicate.planner.cnn import CnnPlanner, OnnxPlanner, onnx_planner
from replicate.planner.common import (
    COST_RULES,
    TRAINED_FOOTPRINT,
    FootholdChoice,
    check_cost_rule,
    check_height_range,
    expected_classes,
    reachable_height_range,
)
from replicate.planner.loading import PLANNER_KINDS, load_planner
from replicate.planner.oracle import OraclePlanner

__all__ = [
    "COST_RULES",
    "PLANNER_KINDS",
    "TRAINED_FOOTPRINT",
    "BaselineConfig",
    "BaselinePlanner",
    "CnnPlanner",
    "FootholdChoice",
    "OnnxPlanner",
    "OraclePlanner",
    "check_cost_rule",
    "check_height_range",
    "expected_classes",
    "load_planner",
    "onnx_planner",
    "reachable_height_range",
    "smallest_eigenvector",
]
