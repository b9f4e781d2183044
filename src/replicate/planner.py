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
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy import ndimage

from replicate.cost import (
    ALPHA_D,
    SMOOTHING,
    NoFeasibleFoothold,
    argmin_cell,
    check_alpha_d,
    check_nominal,
    foothold_total,
)
from replicate.foot import FootShape
from replicate.kinematics import leg_kinematics
from replicate.kinematics.model import check_leg
from replicate.labels import LabelSpec
from replicate.maps import (
    cell_position,
    check_elevation,
    check_heights,
    check_resolution,
    grid,
    infeasible_reason,
    mirror_index,
    mirror_map,
)
from replicate.monotone import MonotoneMap
from replicate.rebalance import ClassTable, default_class_table

__all__ = [
    "COST_RULES",
    "PLANNER_KINDS",
    "TRAINED_FOOTPRINT",
    "BaselineConfig",
    "BaselinePlanner",
    "CnnPlanner",
    "FootholdChoice",
    "OraclePlanner",
    "check_cost_rule",
    "check_height_range",
    "expected_classes",
    "load_planner",
    "reachable_height_range",
]


@dataclass(frozen=True)
class FootholdChoice:
    """A planner's answer, in the map frame of the leg (hip-centred, heights relative to it).

    Attributes
    ----------
    index : (int, int)
        The foothold's cell ``(i, j)`` of the map (axis 0 = x forward, axis 1 = y left).
    position : (float, float, float)
        The cell centre's ``(x, y)`` [m] from the hip (the map's centre) and the map's height
        ``z`` [m] there, relative to the hip (NaN on a missing cell).
    cost : float
        The planner's eq. 1 total there: the smoothed cost map plus ``alpha_d |p - p_n|``, on
        the fractional class index for the CNN and the oracle (0 = the cheapest class), the
        search's distance [m] for the baseline; ``inf`` when no cell was feasible.
    cost_map : ndarray, shape (sx, sy)
        The planner's cost before the smoothing and the distance term (``inf``: infeasible).
    feasible : bool
        Whether any cell was feasible (False: ``index`` is the nominal, a fallback).
    """

    index: tuple[int, int]
    position: tuple[float, float, float]
    cost: float
    cost_map: np.ndarray
    feasible: bool


#: [m] the footprint every training foot had (``FootShape``'s default length x width): the only
#: one the network scores.
TRAINED_FOOTPRINT = (FootShape(0.0, 0.0).length, FootShape(0.0, 0.0).width)

#: The rules turning class probabilities into a cost map (:func:`expected_classes`), the default
#: first (docs/deviations.md, "CNN cost map"); ``"calibrated"`` needs the checkpoint's
#: calibration (:mod:`replicate.calibration`, issue 38).
COST_RULES = ("feasible_expectation", "expected_level", "calibrated")


def check_cost_rule(rule: str) -> str:
    if rule not in COST_RULES:
        raise ValueError(f"unknown cost_rule {rule!r}; rules are {COST_RULES}")
    return rule


def expected_classes(
    probabilities: np.ndarray, rule: str = COST_RULES[0], calibration: MonotoneMap | None = None
) -> np.ndarray:
    """Cost maps ``(N, H, W)`` on the fractional class index from class probabilities
    ``(N, C, H, W)`` (the network's expected cost, Sec. IV-A, on the scale eq. 2's ``alpha_d`` is
    stated in); ``inf`` where the most likely class is the infeasible one (the last), under
    either rule:

    - ``"feasible_expectation"`` (default): the expected class index over the feasible classes,
      their probabilities renormalised to sum to 1: the expected cost given that the cell is
      feasible. Feasibility is decided by the most likely class alone, as the exact oracle's is
      by the workspace border, so near the border a cell costs what its terrain and margin cost,
      not a share of the infeasible class;
    - ``"expected_level"`` (the older rule, its name kept): the expectation over every class
      index with the infeasible class at its own index ``C - 1``, one above the costliest
      feasible class;
    - ``"calibrated"``: the feasible expectation through ``calibration``, a monotone map onto
      the mean true class fit on the validation split (:class:`replicate.monotone.
      MonotoneMap`, :mod:`replicate.calibration`, issue 38): where the network's expectation
      shrinks toward the middle classes, the map stretches it back to the labels' contrast.
    """
    rule = check_cost_rule(rule)
    if rule == "calibrated":
        if calibration is None:
            raise ValueError(
                "cost_rule 'calibrated' needs a calibration (a MonotoneMap); a checkpoint "
                "carries one after replicate.calibration.calibrate_checkpoint"
            )
        return calibration(expected_classes(probabilities, "feasible_expectation"))
    n_classes = probabilities.shape[1]
    index = np.arange(n_classes, dtype=np.float64)
    infeasible = probabilities.argmax(axis=1) == n_classes - 1
    if rule == "expected_level":
        expected = np.einsum("nchw,c->nhw", probabilities, index)
    else:
        feasible = probabilities[:, :-1]
        weight = feasible.sum(axis=1)  # > 0 wherever a feasible class is the most likely
        expected = np.einsum("nchw,c->nhw", feasible, index[:-1]) / np.where(
            infeasible, 1.0, weight
        )
    return np.where(infeasible, np.inf, expected)


def reachable_height_range() -> tuple[float, float]:
    """The hip-relative heights [m] a foothold can physically have, from the leg's kinematics:
    ``(-(max_reach + contact_offset), 0.0)``, about ``(-0.726, 0.0)`` for ANYmal C.

    Below: no FOOT position lies farther than :attr:`~replicate.kinematics.LegKinematics.max_reach`
    (0.719 m) from the hip, and the sole touches the ground ``contact_offset`` (7.5 mm) below the
    FOOT frame. Above: nothing above the hip, which no training patch reaches (hips 0.42-0.60 m
    above the patch's ground) and which needs a knee folded up beside the hip. The conservative
    range :meth:`CnnPlanner.from_checkpoint` uses when a checkpoint records no ``height_range``.
    """
    kin = leg_kinematics("LF")
    return (-(kin.max_reach + kin.contact_offset), 0.0)


def check_height_range(height_range) -> tuple[float, float] | None:
    """``None`` or a ``(min, max)`` pair of finite heights [m] with min < max, as floats."""
    if height_range is None:
        return None
    try:
        lo, hi = (float(v) for v in height_range)
    except (TypeError, ValueError):
        raise ValueError(
            f"height_range must be a (min, max) pair of heights in metres, got {height_range!r}"
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"height_range must be finite with min < max, got {height_range!r}")
    return lo, hi


def _check_many(elevations: Sequence, nominals: Sequence, legs: Sequence) -> None:
    if not len(elevations) == len(nominals) == len(legs):
        raise ValueError(f"{len(elevations)} maps, {len(nominals)} nominals and {len(legs)} legs")


class _Planner:
    """Shared plan(): mirror to LF, cost map, eq. 1's objective (:func:`~replicate.cost.
    foothold_total`: smoothing and distance term), argmin, mirror back."""

    resolution: float = 0.02
    alpha_d: float = ALPHA_D  # [classes per metre], added to the class-index cost map
    smoothing: int = SMOOTHING

    def _set_selection(self, resolution: float, alpha_d: float, smoothing: int) -> None:
        """Validate and keep the selection parameters of eqs. 1 and 2: ``alpha_d`` in classes
        per metre, added to the cost map's fractional class index."""
        self.resolution = check_resolution(resolution)
        if not isinstance(smoothing, int) or smoothing < 1 or smoothing % 2 == 0:
            raise ValueError(f"smoothing must be a positive odd number of cells, got {smoothing!r}")
        self.alpha_d, self.smoothing = check_alpha_d(alpha_d), smoothing

    def cost_map(self, elevation: np.ndarray, foot: FootShape) -> np.ndarray:  # LF frame
        raise NotImplementedError

    def plan(
        self, elevation: np.ndarray, nominal: tuple[int, int], foot: FootShape, leg: str = "LF"
    ) -> FootholdChoice:
        """The foothold of eq. 1 for ``leg`` on its hip-centred map.

        Parameters
        ----------
        elevation : ndarray, shape (40, 40)
            Heights [m] relative to the leg's hip (the ground near -0.54 m), 0.02 m cells, axis
            0 = x forward, axis 1 = y left, centred on the hip; NaN = missing.
        nominal : (int, int)
            The nominal foothold's cell ``(i, j)`` (eq. 2's ``p_n``).
        foot : FootShape
            The foot ``(C_p, C_r)`` [1/m] (:class:`replicate.foot.FootShape`).
        leg : {"LF", "RF", "LH", "RH"}
            Planned on the map mirrored to LF's (docs/conventions.md) and mirrored back.

        Returns
        -------
        FootholdChoice
            The cell, its position [m], the cost.

        Raises
        ------
        NoFeasibleFoothold
            When no cell is feasible, naming why; its ``fallback`` is the nominal's
            :class:`FootholdChoice` (``feasible=False``), which a walk may go on with.
        ValueError
            A map that is not one, heights beyond +-2 m (millimetres, a world frame:
            :func:`replicate.maps.check_heights`), a nominal off the map, an unknown leg.
        """
        elevation = check_heights(elevation)
        check_leg(leg)
        nominal = check_nominal(elevation.shape, nominal)
        cost = self.cost_map(mirror_map(elevation, leg), foot)
        return self._select(elevation, nominal, leg, cost)

    def total_map(
        self, elevation: np.ndarray, nominal: tuple[int, int], foot: FootShape, leg: str = "LF"
    ) -> np.ndarray:
        """Eq. 1's objective over ``leg``'s map, in its frame: the smoothed cost map plus
        ``alpha_d`` times the distance from ``nominal`` (what :meth:`plan` minimises)."""
        elevation = check_heights(elevation)
        check_leg(leg)
        nominal = check_nominal(elevation.shape, nominal)
        cost = self.cost_map(mirror_map(elevation, leg), foot)
        index = mirror_index(nominal, elevation.shape, leg)
        total = foothold_total(cost, index, self.alpha_d, self.resolution, self.smoothing)
        return mirror_map(total, leg)

    def _select(
        self, elevation: np.ndarray, nominal: tuple[int, int], leg: str, cost: np.ndarray
    ) -> FootholdChoice:
        """Eq. 1's choice on ``cost`` (the LF frame's map of ``leg``'s checked ``elevation``)."""
        total = foothold_total(
            cost,
            mirror_index(nominal, elevation.shape, leg),
            self.alpha_d,
            self.resolution,
            self.smoothing,
        )
        return self._choice(elevation, mirror_map(cost, leg), mirror_map(total, leg), nominal)

    def plan_many(
        self,
        elevations: Sequence[np.ndarray],
        nominals: Sequence[tuple[int, int]],
        foot: FootShape,
        legs: Sequence[str],
    ) -> list[FootholdChoice]:
        """:meth:`plan` of several maps in one call (e.g. the four legs of a gait cycle, each on
        its own hip-centred map); the same choices as one :meth:`plan` per map. The CNN planner
        runs its network once on the batch."""
        _check_many(elevations, nominals, legs)
        return [
            self.plan(e, n, foot, leg) for e, n, leg in zip(elevations, nominals, legs, strict=True)
        ]

    def _choice(
        self, elevation: np.ndarray, cost: np.ndarray, total: np.ndarray, nominal: tuple[int, int]
    ) -> FootholdChoice:
        best = argmin_cell(total)
        index = best if best is not None else nominal
        x, y = cell_position(index, elevation.shape, self.resolution)
        choice = FootholdChoice(
            index=index,
            position=(x, y, float(elevation[index])),
            cost=float(total[index]) if best is not None else math.inf,
            cost_map=cost,
            feasible=best is not None,
        )
        if best is None:
            reason = infeasible_reason(elevation, getattr(self, "height_range", None))
            raise NoFeasibleFoothold(f"{type(self).__name__}: {reason}", fallback=choice)
        return choice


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


class CnnPlanner(_Planner):
    """The paper's planner: the network's expected cost, smoothed, plus the distance term.

    ``height_range``: the ``(min, max)`` hip-relative heights [m] the network was trained on.
    Cells outside it are infeasible (``inf`` cost): the network has never seen such heights and
    would extrapolate (a hole 1 km deep would look like ordinary ground); the network reads them
    clipped to the range, so that their neighbours still see a drop or a wall. ``None`` (the
    constructor's default) checks nothing. :meth:`from_checkpoint` takes the range the
    checkpoint records (``"height_range"``, over its training inputs), else the physical
    :func:`reachable_height_range`.

    ``cost_rule``: how class probabilities become a cost map, one of :data:`COST_RULES`
    (:func:`expected_classes`): the expected class index over the feasible classes, renormalised
    (default), the older expectation over every class index, or the feasible expectation through
    ``calibration`` (``"calibrated"``; :meth:`from_checkpoint` reads the checkpoint's).

    ``threads``: PyTorch's intra-op threads while the network runs (set for the call, then
    restored). One by default: at batch 1 a second thread gains little on an idle 2-core CPU and
    costs up to 100x when another process holds the other core (environment.md, "Planning
    latency"); ``None`` leaves PyTorch's own setting.

    ``network_ms``: the wall time [ms] of the network (:meth:`probabilities`) in the latest
    :meth:`cost_maps` call, the rest of a :meth:`plan` being the inputs' filling, eq. 9's cost on
    the class index and eq. 1's selection (the walk logs both per step); ``None`` before any.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        table: ClassTable,
        resolution: float = 0.02,
        alpha_d: float = ALPHA_D,
        patch_cells: int = 40,
        eager: torch.nn.Module | None = None,
        smoothing: int = SMOOTHING,
        height_range: tuple[float, float] | None = None,
        threads: int | None = 1,
        cost_rule: str = COST_RULES[0],
        calibration: MonotoneMap | None = None,
    ) -> None:
        if not isinstance(table, ClassTable):
            raise TypeError(f"table must be a ClassTable, got {type(table).__name__}")
        integral = isinstance(patch_cells, int | float | np.integer) and not isinstance(
            patch_cells, bool
        )
        if not integral or not math.isfinite(patch_cells) or patch_cells != int(patch_cells):
            raise ValueError(f"patch_cells must be a whole number of cells, got {patch_cells!r}")
        if patch_cells < 1:
            raise ValueError(f"patch_cells must be positive, got {patch_cells!r}")
        patch_cells = int(patch_cells)
        self._set_selection(resolution, alpha_d, smoothing)
        self.height_range = check_height_range(height_range)
        self.model = model.eval()
        self.eager = eager  # the eager network behind an optimised ``model``, when known
        self.table = table
        self.patch_cells = patch_cells
        if threads is not None and (not isinstance(threads, int) or threads < 1):
            raise ValueError(f"threads must be a positive int or None, got {threads!r}")
        self.threads = threads
        self.cost_rule = check_cost_rule(cost_rule)
        if calibration is not None and not isinstance(calibration, MonotoneMap):
            raise TypeError(f"calibration must be a MonotoneMap, got {type(calibration).__name__}")
        if self.cost_rule == "calibrated" and calibration is None:
            raise ValueError(
                "cost_rule 'calibrated' needs a calibration: this checkpoint carries none "
                "(replicate.calibration.calibrate_checkpoint fits one on its validation split)"
            )
        self.calibration = calibration
        self.network_ms: float | None = None

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, optimise: bool = True, backend: str | None = None, **selection
    ) -> CnnPlanner:
        """A planner from a ``best.pt``, its network run by ``backend`` (one of
        :data:`replicate.export.BACKENDS`; environment.md, "Planning latency"):

        - ``"onnxruntime"`` (the default): :class:`replicate.export.OnnxPlanner` on ``best.onnx``
          beside the checkpoint, exported when missing or stale and checked against the eager
          network (:func:`replicate.export.onnx_planner`); TorchScript, with a warning that
          names the reason, when ONNX Runtime cannot run it;
        - ``"torchscript"``: the frozen TorchScript graph (the fallback, and the reference for
          the speed);
        - ``"eager"``: the network as trained (the reference for the outputs); so is
          ``optimise=False``, the older spelling.

        Its ``height_range`` is the checkpoint's (the training inputs' ``[min, max]``), else
        :func:`reachable_height_range`; a ``height_range`` keyword overrides both. Its
        ``calibration`` is the checkpoint's (``"calibration"``), when it carries one.
        """
        from replicate.checkpoint import load_checkpoint, model_from_checkpoint
        from replicate.export import check_backend, onnx_planner
        from replicate.model import optimise_for_inference

        backend = check_backend(backend, optimise)
        if backend == "onnxruntime":
            return onnx_planner(path, **selection)
        ckpt = load_checkpoint(path)
        model = model_from_checkpoint(ckpt)
        table = ClassTable.from_dict(ckpt["class_table"])
        if "height_range" not in selection:
            recorded = ckpt.get("height_range")
            try:
                selection["height_range"] = (
                    reachable_height_range() if recorded is None else check_height_range(recorded)
                )
            except ValueError as err:
                raise ValueError(
                    f"{path}: the checkpoint's height_range is unusable: {err}"
                ) from None
        if "calibration" not in selection and ckpt.get("calibration") is not None:
            selection["calibration"] = MonotoneMap.from_dict(ckpt["calibration"])
        net = optimise_for_inference(model) if backend == "torchscript" else model
        return cls(net, table, patch_cells=model.config.patch_cells, eager=model, **selection)

    @property
    def backend(self) -> str:
        """What runs the network: ``"torchscript"`` (a frozen graph) or ``"eager"``."""
        return "torchscript" if isinstance(self.model, torch.jit.ScriptModule) else "eager"

    def cost_maps(self, elevations: np.ndarray, feet: Sequence[FootShape]) -> np.ndarray:
        """Batched expected-class maps ``(N, 40, 40)`` of N maps (LF frame), one foot each, by
        ``cost_rule``; ``inf`` where the infeasible class is the most likely, the cell is missing
        or its height lies outside ``height_range``."""
        maps = np.asarray(elevations, dtype=np.float32)
        n = self.patch_cells
        if maps.ndim != 3 or maps.shape[1:] != (n, n):
            raise ValueError(f"the network takes {n} x {n} maps, got shape {maps.shape[1:]}")
        if len(feet) != len(maps):
            raise ValueError(f"{len(maps)} maps but {len(feet)} feet")
        for foot in feet:
            if (foot.length, foot.width) != TRAINED_FOOTPRINT:
                raise ValueError(
                    f"the network was trained on the {TRAINED_FOOTPRINT[0]} x "
                    f"{TRAINED_FOOTPRINT[1]} m footprint, not {foot.length} x {foot.width} m: it "
                    "cannot score another sole's length or width (the oracle, "
                    "load_planner('oracle'), computes the analytic cost of any footprint)"
                )
            if not foot.within_trained_range:
                warnings.warn(
                    f"foot (C_p, C_r) = ({foot.cp}, {foot.cr}) lies outside the trained range "
                    "[-2.4, 2.4]^2: the network is extrapolating",
                    stacklevel=3,
                )
        missing = np.isnan(maps)
        if self.height_range is not None:
            lo, hi = self.height_range
            outside = ~missing & ((maps < lo) | (maps > hi))
            with warnings.catch_warnings():  # a map wholly missing or outside: all-NaN median
                warnings.simplefilter("ignore", RuntimeWarning)
                median = np.nanmedian(np.where(outside, np.nan, maps), axis=(1, 2), keepdims=True)
            maps = np.clip(maps, lo, hi)  # NaN stays NaN
        else:
            outside = np.zeros_like(missing)
            median = np.nanmedian(maps, axis=(1, 2), keepdims=True)
        filled = np.where(missing, median, maps)
        filled = np.ascontiguousarray(np.nan_to_num(filled, nan=0.0), dtype=np.float32)[:, None]
        f = np.array([[foot.cp, foot.cr] for foot in feet], dtype=np.float32).reshape(-1, 2)
        start = time.perf_counter()
        p = self.probabilities(filled, f)
        self.network_ms = (time.perf_counter() - start) * 1e3
        costs = expected_classes(p, self.cost_rule, self.calibration)
        return np.where(missing | outside, np.inf, costs)

    def probabilities(self, elevations: np.ndarray, feet: np.ndarray) -> np.ndarray:
        """Class probabilities ``(N, C, H, W)`` of the network's inputs: elevations
        ``(N, 1, H, W)`` float32 without NaN (missing cells filled), feet ``(N, 2)`` float32."""
        x, f = torch.from_numpy(elevations), torch.from_numpy(feet)
        previous = torch.get_num_threads()
        if self.threads is not None and self.threads != previous:
            torch.set_num_threads(self.threads)
        try:
            with torch.inference_mode():
                return torch.softmax(self.model(x, f), dim=1).numpy()
        finally:
            if torch.get_num_threads() != previous:
                torch.set_num_threads(previous)

    def cost_map(self, elevation: np.ndarray, foot: FootShape) -> np.ndarray:
        return self.cost_maps(elevation[None], [foot])[0]

    def plan_many(
        self,
        elevations: Sequence[np.ndarray],
        nominals: Sequence[tuple[int, int]],
        foot: FootShape,
        legs: Sequence[str],
    ) -> list[FootholdChoice]:
        _check_many(elevations, nominals, legs)
        if not len(elevations):
            return []
        elevations = [check_heights(e) for e in elevations]
        nominals = [check_nominal(e.shape, n) for e, n in zip(elevations, nominals, strict=True)]
        for leg in legs:
            check_leg(leg)
        mirrored = np.stack([mirror_map(e, leg) for e, leg in zip(elevations, legs, strict=True)])
        costs = self.cost_maps(mirrored, [foot] * len(mirrored))
        return [
            self._select(elevation, nominal, leg, cost)
            for elevation, nominal, leg, cost in zip(elevations, nominals, legs, costs, strict=True)
        ]


@dataclass(frozen=True)
class BaselineConfig:
    """The point-contact planner's public configuration (docs/design.md, "Planners")."""

    smoothing_radius: float = 0.06  # [m] elevation_smooth: mean of valid cells within it
    normal_radius: float = 0.05  # [m] PCA normals over the points within it
    critical_slope: float = 0.6  # [rad]
    critical_roughness: float = 0.1  # [m]
    score_threshold: float = 0.5
    search_radius: float = 0.175  # [m] spiral search around the nominal foothold
    disc_radius: float = 0.045  # [m] a foothold's disc must be wholly traversable
    height_offset: float = 0.01  # [m] added to the disc's mean elevation
    step_filter: bool = False  # the older traversability chain's step filter (option)
    step_radius: float = 0.04  # [m]
    critical_step: float = 0.12  # [m]

    def __post_init__(self) -> None:
        def number(name: str) -> float:
            value = getattr(self, name)
            ok = isinstance(value, int | float | np.integer | np.floating)
            if isinstance(value, bool) or not ok or not math.isfinite(value):
                raise ValueError(f"BaselineConfig.{name} must be a finite number, got {value!r}")
            return float(value)

        for name in (
            "smoothing_radius",
            "normal_radius",
            "search_radius",
            "disc_radius",
            "step_radius",
            "critical_slope",
            "critical_roughness",
            "critical_step",
        ):
            if number(name) <= 0:
                raise ValueError(
                    f"BaselineConfig.{name} must be positive, got {getattr(self, name)}"
                )
        if not 0 < number("score_threshold") <= 1:
            raise ValueError(
                f"BaselineConfig.score_threshold must lie in (0, 1] (the score's range), got "
                f"{self.score_threshold}"
            )
        number("height_offset")
        if not isinstance(self.step_filter, bool | np.bool_):
            raise ValueError(f"BaselineConfig.step_filter must be a bool, got {self.step_filter!r}")


def smallest_eigenvector(a: np.ndarray) -> np.ndarray:
    """Unit eigenvector of the smallest eigenvalue of symmetric 3 x 3 matrices ``(..., 3, 3)``.

    Closed form (about 20x faster than ``numpy.linalg.eigh`` on 1,600 small matrices): the
    smallest eigenvalue by the trigonometric solution of the characteristic cubic, then the
    largest cross product of two rows of ``A - lambda I``. Sign arbitrary; isotropic or degenerate
    matrices return ``(0, 0, 1)``.
    """
    a11, a22, a33 = a[..., 0, 0], a[..., 1, 1], a[..., 2, 2]
    a12, a13, a23 = a[..., 0, 1], a[..., 0, 2], a[..., 1, 2]
    q = (a11 + a22 + a33) / 3.0
    p1 = a12**2 + a13**2 + a23**2
    p2 = (a11 - q) ** 2 + (a22 - q) ** 2 + (a33 - q) ** 2 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    safe = np.where(p > 0, p, 1.0)
    b11, b22, b33 = (a11 - q) / safe, (a22 - q) / safe, (a33 - q) / safe
    b12, b13, b23 = a12 / safe, a13 / safe, a23 / safe
    det = b11 * (b22 * b33 - b23**2) - b12 * (b12 * b33 - b23 * b13) + b13 * (b12 * b23 - b22 * b13)
    phi = np.arccos(np.clip(det / 2.0, -1.0, 1.0)) / 3.0
    lam = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)  # the smallest root
    rows = a - lam[..., None, None] * np.eye(3)
    r0, r1, r2 = rows[..., 0, :], rows[..., 1, :], rows[..., 2, :]
    crosses = np.stack([np.cross(r0, r1), np.cross(r0, r2), np.cross(r1, r2)], axis=-2)
    norms = np.linalg.norm(crosses, axis=-1)
    best = np.take_along_axis(crosses, norms.argmax(axis=-1)[..., None, None], axis=-2)[..., 0, :]
    length = norms.max(axis=-1)
    ok = length > 1e-12 * np.maximum(p, 1e-300) ** 2
    unit = best / np.where(ok, length, 1.0)[..., None]
    return np.where(ok[..., None], unit, np.array([0.0, 0.0, 1.0]))


@functools.lru_cache(maxsize=32)
def _disc(radius: float, resolution: float) -> np.ndarray:
    """Boolean disc footprint of ``radius`` on the grid (cached, read-only)."""
    r = math.floor(radius / resolution + 1e-9)
    i, j = np.mgrid[-r : r + 1, -r : r + 1]
    disc = (i**2 + j**2) * resolution**2 <= radius**2 + 1e-12
    disc.setflags(write=False)
    return disc


class BaselinePlanner(_Planner):
    """The point-contact baseline: slope/roughness traversability and a spiral disc search."""

    def __init__(self, config: BaselineConfig | None = None, resolution: float = 0.02) -> None:
        if config is not None and not isinstance(config, BaselineConfig):
            raise TypeError(f"config must be a BaselineConfig, got {type(config).__name__}")
        self.config = config or BaselineConfig()
        # The spiral search replaces eq. 1's selection; alpha_d and smoothing keep their defaults.
        self._set_selection(resolution, ALPHA_D, SMOOTHING)

    def traversability(self, elevation: np.ndarray) -> dict[str, np.ndarray]:
        """Smoothed elevation, slope [rad], roughness [m], score and the traversable mask."""
        c, res = self.config, self.resolution
        h = check_elevation(elevation)
        valid = np.isfinite(h)
        z = np.where(valid, h, 0.0)
        w = valid.astype(np.float64)

        def disc_sum(values: np.ndarray, radius: float) -> np.ndarray:
            return ndimage.correlate(values, _disc(radius, res).astype(float), mode="constant")

        count_s = disc_sum(w, c.smoothing_radius)
        smooth = np.where(
            count_s > 0, disc_sum(z * w, c.smoothing_radius) / np.maximum(count_s, 1), np.nan
        )
        # PCA normals: the covariance of the valid points within normal_radius, per cell.
        x, y = grid(h.shape, res)
        pts = (x, y, z)
        n = disc_sum(w, c.normal_radius)
        mean = [disc_sum(p * w, c.normal_radius) / np.maximum(n, 1) for p in pts]
        cov = np.empty((*h.shape, 3, 3))
        for a in range(3):
            for b in range(a, 3):
                m = disc_sum(pts[a] * pts[b] * w, c.normal_radius) / np.maximum(n, 1)
                cov[..., a, b] = cov[..., b, a] = m - mean[a] * mean[b]
        normal = smallest_eigenvector(cov)
        nz = np.abs(normal[..., 2])  # flipped to +z
        slope = np.arccos(np.clip(nz, 0.0, 1.0))
        slope = np.where(n >= 3, slope, np.nan)
        roughness = np.abs(h - smooth)
        score = np.maximum(
            0.5 * (1 - slope / c.critical_slope) + 0.5 * (1 - roughness / c.critical_roughness), 0
        )
        traversable = (score >= c.score_threshold) & valid & np.isfinite(score)
        if c.step_filter:
            fp = _disc(c.step_radius, res)
            high = ndimage.maximum_filter(np.where(valid, h, -np.inf), footprint=fp, mode="nearest")
            low = ndimage.minimum_filter(np.where(valid, h, np.inf), footprint=fp, mode="nearest")
            traversable &= (high - low) <= c.critical_step
        return {
            "smooth": smooth,
            "slope": slope,
            "roughness": roughness,
            "score": np.nan_to_num(score, nan=0.0),
            "traversable": traversable,
        }

    def cost_map(self, elevation: np.ndarray, foot: FootShape) -> np.ndarray:
        """``1 - score`` (0 = best), ``inf`` where not traversable (the foot is ignored)."""
        t = self.traversability(elevation)
        return np.where(t["traversable"], 1.0 - t["score"], np.inf)

    def plan(
        self, elevation: np.ndarray, nominal: tuple[int, int], foot: FootShape, leg: str = "LF"
    ) -> FootholdChoice:
        """The first cell outwards from the nominal (by distance, then angle) whose disc of
        ``disc_radius`` is wholly traversable, within ``search_radius`` and reachable; its height is
        the disc's mean + ``height_offset``. Otherwise the nominal foothold (``feasible=False``)."""
        c, res = self.config, self.resolution
        elevation = check_heights(elevation)
        check_leg(leg)
        nominal = check_nominal(elevation.shape, nominal)
        t = self.traversability(elevation)
        disc = _disc(c.disc_radius, res)
        whole = ndimage.binary_erosion(t["traversable"], structure=disc, border_value=0)
        i, j = np.indices(elevation.shape)
        di, dj = i - nominal[0], j - nominal[1]
        dist = np.hypot(di, dj) * res
        candidates = whole & (dist <= c.search_radius + 1e-9)
        cost = np.where(t["traversable"], 1.0 - t["score"], np.inf)
        if candidates.any():
            ci, cj = np.nonzero(candidates)
            angle = np.mod(np.arctan2(dj[ci, cj], di[ci, cj]), 2 * np.pi)
            order = np.lexsort((angle, np.round(dist[ci, cj], 9)))  # spiral: distance, then angle
            ci, cj = ci[order], cj[order]
            disc_mean = (
                ndimage.correlate(np.nan_to_num(elevation), disc.astype(float), mode="nearest")
                / disc.sum()
            )
            x, y = cell_position((ci, cj), elevation.shape, res)
            z = disc_mean[ci, cj] + c.height_offset
            kin = leg_kinematics(leg)
            targets = kin.hip + np.stack([x, y, z + kin.contact_offset], axis=1)
            _, reachable = kin.inverse(targets)  # the leg must reach it
            if reachable.any():
                k = int(np.argmax(reachable))
                index = (int(ci[k]), int(cj[k]))
                position = (float(x[k]), float(y[k]), float(z[k]))
                return FootholdChoice(index, position, float(dist[index]), cost, True)
        x, y = cell_position(nominal, elevation.shape, res)
        fallback = FootholdChoice(
            nominal, (x, y, float(np.nan_to_num(elevation[nominal]))), math.inf, cost, False
        )
        reason = infeasible_reason(elevation, None)
        if reason.startswith("no cell is feasible"):
            reason = (
                f"no disc of {c.disc_radius} m within {c.search_radius} m of the nominal is "
                "wholly traversable and within reach"
            )
        raise NoFeasibleFoothold(f"BaselinePlanner: {reason}", fallback=fallback)


#: The planners :func:`load_planner` builds, by name.
PLANNER_KINDS = ("cnn", "oracle", "baseline")


def load_planner(kind: str = "cnn", checkpoint: str | Path | None = None, **selection):
    """A ready planner in one line: ``"cnn"`` (the paper's, :meth:`CnnPlanner.from_checkpoint`:
    ONNX Runtime on the ``best.onnx`` beside the checkpoint), ``"oracle"`` (the exact analytic
    cost on the network's label spec and class table, :meth:`OraclePlanner.from_checkpoint`) or
    ``"baseline"`` (the point-contact planner; no network). ``checkpoint``: a ``best.pt``;
    ``None`` is the committed network behind README's numbers
    (:func:`replicate.paths.default_network`, ``figures/default/network/best.pt``).
    ``selection``: the planner's keywords (``alpha_d`` [classes per metre], ``smoothing``, ...;
    the baseline's ``config``, ``resolution``).

    Every planner answers :meth:`plan` with a :class:`FootholdChoice` (a cell ``(i, j)`` of the
    hip-centred map, its position in metres, the cost) on maps of heights in metres relative to
    the hip (docs/conventions.md)."""
    from replicate.paths import default_network

    if kind not in PLANNER_KINDS:
        raise ValueError(f"unknown planner kind {kind!r}; choose one of {PLANNER_KINDS}")
    if kind == "baseline":
        return BaselinePlanner(**selection)
    path = Path(checkpoint) if checkpoint is not None else default_network()
    if not path.is_file():
        raise FileNotFoundError(
            f"no network at {path}"
            + (
                ": the committed default network is figures/default/network/best.pt of the "
                "repository (a checkout without it: `make reproduce` trains one under data/)"
                if checkpoint is None
                else ""
            )
        )
    if kind == "oracle":
        return OraclePlanner.from_checkpoint(path, **selection)
    return CnnPlanner.from_checkpoint(path, **selection)
