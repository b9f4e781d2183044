"""What every planner shares (paper Sec. III, eq. 1): the answer (:class:`FootholdChoice`), the
rules turning class probabilities into a cost map (:func:`expected_classes`), the heights a
network may be asked about, and ``plan()`` itself (:class:`_Planner`: mirror to LF, cost map,
eq. 1's objective, argmin, mirror back). No PyTorch."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from replicate.backends import (
    COST_RULES,
    check_cost_rule,
    check_height_range,
    reachable_height_range,
)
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
from replicate.kinematics.model import check_leg
from replicate.maps import (
    cell_position,
    check_heights,
    check_resolution,
    infeasible_reason,
    mirror_index,
    mirror_map,
)
from replicate.monotone import MonotoneMap

__all__ = [
    "COST_RULES",
    "TRAINED_FOOTPRINT",
    "FootholdChoice",
    "check_cost_rule",
    "check_height_range",
    "expected_classes",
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
