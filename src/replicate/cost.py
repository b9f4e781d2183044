"""The analytic terrain cost of a foothold (paper Sec. III-C, eqs. 6, 7; selection eqs. 1, 2, 9).

For every candidate cell of an elevation map (float array ``(sx, sy)``, axis 0 = x, cells of
``resolution`` metres, NaN = missing) the terrain under the foot's footprint is fitted by least
squares with

    h(x, y) ~ c0 + cx1 x + cx2 x^2 + cy1 y + cy2 y^2     (eq. 5's form, footprint coordinates)

and scored against the foot's own coefficients ``(0, 0, C_p, 0, C_r)`` (eq. 6):

    J_e = a_f J_f + sum_{n=x,y} sum_{i=1,2} a_{n,i} / (c_max - c_min)_{n,i} |c_foot_{n,i} - c_{n,i}|

with ``J_f = sum |fit - h|`` over the footprint (eq. 7). Offsets are not compared (a_{n,0} = 0).

The fit is one fixed linear operator for every cell (the design matrix depends only on the
footprint), so the whole map is one matrix product over the sliding windows of the map. Cells
whose footprint leaves the map are padded with the map's own edge values (a label is then a
function of the map alone). A cell whose footprint touches a missing (NaN) cell is infeasible:
its residual and cost are ``inf`` and its coefficients NaN.

The footprint's geometry on the grid (which cells, where its centre lies) is
:meth:`replicate.foot.FootShape.footprint_window`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.ndimage import uniform_filter

from replicate.foot import FootShape
from replicate.maps import check_elevation, check_heights, check_resolution, edge_pad

__all__ = [
    "ALPHA_D",
    "COEFFICIENT_NAMES",
    "SMOOTHING",
    "CostNormalisers",
    "CostWeights",
    "NoFeasibleFoothold",
    "TerrainFit",
    "argmin_cell",
    "check_alpha_d",
    "check_nominal",
    "cost_from_fit",
    "distance_cost",
    "fit_operator",
    "fit_terrain",
    "foothold_total",
    "plan_or_fallback",
    "select_foothold",
    "smooth_cost",
    "terrain_cost",
]

#: eq. 2's weight, the paper's alpha_d = 35, read as [classes per metre]: the network outputs
#: class indices, so a foothold one metre away costs 35 classes, added to the (fractional) class
#: index of the cost map (docs/deviations.md row 24).
ALPHA_D = 35.0
#: [cells] side of the moving average applied to a cost map before the argmin (paper: 5 x 5).
SMOOTHING = 5

#: Order of the fitted coefficients along the last axis of :attr:`TerrainFit.coefficients`.
COEFFICIENT_NAMES = ("c0", "cx1", "cx2", "cy1", "cy2")


class NoFeasibleFoothold(ValueError):
    """Raised when a cost map has no finite (feasible) cell to choose; the message names why.
    ``fallback``: what a caller that walks on may use instead (a planner's
    :class:`~replicate.planner.FootholdChoice` at the nominal cell, ``feasible=False``), or
    ``None``."""

    def __init__(self, message: str, fallback: object = None) -> None:
        super().__init__(message)
        self.fallback = fallback


def plan_or_fallback(planner: Any, *args: Any) -> Any:
    """``planner.plan(*args)``, or, where no cell is feasible, the
    :class:`NoFeasibleFoothold`'s ``fallback`` (the nominal cell, ``feasible=False``): what a
    caller that scores or times plans over many maps, as the walk does, goes on with."""
    try:
        return planner.plan(*args)
    except NoFeasibleFoothold as err:
        return err.fallback


@dataclass(frozen=True)
class CostWeights:
    """Scaling coefficients of eq. 6 (paper values: a_f = 2, a_{n,i} = 0.25; a_{n,0} = 0)."""

    alpha_f: float = 2.0  # weight of the fit residual J_f [1/m]
    alpha_x1: float = 0.25  # slope along x
    alpha_x2: float = 0.25  # curvature along x (pitch)
    alpha_y1: float = 0.25  # slope along y
    alpha_y2: float = 0.25  # curvature along y (roll)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"CostWeights.{f.name} must be finite and >= 0, got {value!r}")


@dataclass(frozen=True)
class CostNormalisers:
    """The ranges ``c_max - c_min`` of eq. 6, per compared coefficient.

    The defaults are physical ranges, used until a dataset measures its own on its world map
    (the dataset stores the measured ones in its metadata and passes them here):

    - slopes ``cx1``, ``cy1``: 2.0, the span of gradients within +-45 deg, beyond which no foot
      can stand;
    - curvatures ``cx2``, ``cy2``: 4.8 [1/m], the span of the foot design space [-2.4, 2.4], so
      that the worst mismatch between two designed feet costs ``a_{n,2}``.
    """

    cx1: float = 2.0
    cx2: float = 4.8
    cy1: float = 2.0
    cy2: float = 4.8

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"CostNormalisers.{f.name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True)
class TerrainFit:
    """The per-cell least-squares fit of the terrain under a footprint (eqs. 5, 7).

    Attributes
    ----------
    coefficients : ndarray, shape (sx, sy, 5)
        ``(c0, cx1, cx2, cy1, cy2)`` per candidate cell, in footprint coordinates (metres from the
        footprint's centre); NaN where the footprint touches missing data.
    residual : ndarray, shape (sx, sy)
        ``J_f`` of eq. 7: the sum of absolute fit residuals over the footprint [m]; ``inf`` where
        the footprint touches missing data.
    """

    coefficients: np.ndarray
    residual: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """Cells whose footprint holds no missing data, bool ``(sx, sy)``."""
        return np.isfinite(self.residual)


def fit_operator(foot: FootShape, resolution: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """The fixed linear maps from a footprint's heights to its fit (eqs. 5, 7).

    Returns
    -------
    solve : ndarray, shape (5, nx * ny)
        Least-squares solution operator (the pseudo-inverse of the design matrix): ``solve @ h``
        gives ``(c0, cx1, cx2, cy1, cy2)`` for the window heights ``h`` flattened row-major.
    residual : ndarray, shape (nx * ny, nx * ny)
        ``I - A solve``: ``residual @ h`` is ``h - fit`` at every footprint cell.
    """
    solve, residual, _ = _fit_operator(foot.length, foot.width, check_resolution(resolution))
    return solve, residual


@functools.lru_cache(maxsize=32)
def _fit_operator(
    length: float, width: float, resolution: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x, y = FootShape(0.0, 0.0, length, width).footprint_offsets(resolution)
    gx, gy = np.meshgrid(x, y, indexing="ij")
    gx, gy = gx.ravel(), gy.ravel()
    design = np.stack([np.ones_like(gx), gx, gx**2, gy, gy**2], axis=1)  # (nx*ny, 5)
    solve = np.linalg.pinv(design)
    residual = np.eye(design.shape[0]) - design @ solve
    for array in (solve, residual, design):
        array.setflags(write=False)
    return solve, residual, design


def _check_elevation(elevation: np.ndarray, foot: FootShape, resolution: float) -> np.ndarray:
    elevation = check_elevation(elevation)
    nx, ny = foot.footprint_cells(resolution)
    if elevation.shape[0] < nx or elevation.shape[1] < ny:
        raise ValueError(
            f"the foot's footprint ({nx} x {ny} cells at {resolution} m) does not fit in the "
            f"{elevation.shape[0]} x {elevation.shape[1]} map"
        )
    return elevation


def _windows(values: np.ndarray, foot: FootShape, resolution: float) -> np.ndarray:
    """Footprint windows of every cell, edge-padded: ``(sx, sy, nx, ny)`` view."""
    pad = foot.footprint_window(resolution)
    padded = edge_pad(values, pad)
    return sliding_window_view(padded, foot.footprint_cells(resolution))


def fit_terrain(elevation: np.ndarray, foot: FootShape, resolution: float = 0.02) -> TerrainFit:
    """Least-squares quadratic fit under the footprint at every cell, and ``J_f`` (eqs. 5, 7).

    Parameters
    ----------
    elevation : ndarray, shape (sx, sy)
        Heights [m], axis 0 along x (the footprint's long axis); NaN marks missing cells.
    foot : FootShape
        Only its footprint size matters for the fit.
    resolution : float
        Cell size [m].

    Returns
    -------
    TerrainFit
        Coefficients ``(sx, sy, 5)`` and residual ``J_f`` ``(sx, sy)``, float64.
    """
    resolution = check_resolution(resolution)
    elevation = _check_elevation(elevation, foot, resolution)
    sx, sy = elevation.shape
    missing = np.isnan(elevation)
    has_missing = bool(missing.any())
    heights = np.where(missing, 0.0, elevation) if has_missing else elevation

    solve, _, design = _fit_operator(foot.length, foot.width, resolution)
    windows = _windows(heights, foot, resolution).reshape(sx * sy, design.shape[0])  # (N, nx*ny)
    coefficients = windows @ solve.T  # (N, 5)
    # Residual h - A c in place: two thin matmuls beat the (nx*ny)^2 residual operator here.
    windows -= coefficients @ design.T
    np.abs(windows, out=windows)
    residual = windows.sum(axis=1).reshape(sx, sy)
    coefficients = coefficients.reshape(sx, sy, 5)

    if has_missing:
        touched = _windows(missing, foot, resolution).any(axis=(2, 3))
        coefficients[touched] = np.nan
        residual[touched] = np.inf
    return TerrainFit(coefficients=coefficients, residual=residual)


def cost_from_fit(
    fit: TerrainFit,
    foot: FootShape,
    weights: CostWeights | None = None,
    normalisers: CostNormalisers | None = None,
) -> np.ndarray:
    """``J_e`` of eq. 6 for one foot from a terrain fit, ``(sx, sy)``; ``inf`` where infeasible.

    The fit does not depend on the sole's curvature, only on its footprint: fit once, then score
    every foot of the same footprint with this function.
    """
    weights = CostWeights() if weights is None else weights
    normalisers = CostNormalisers() if normalisers is None else normalisers
    c = fit.coefficients
    c_foot = foot.coefficients
    scale = np.array(
        [
            0.0,
            weights.alpha_x1 / normalisers.cx1,
            weights.alpha_x2 / normalisers.cx2,
            weights.alpha_y1 / normalisers.cy1,
            weights.alpha_y2 / normalisers.cy2,
        ]
    )
    valid = fit.valid
    with np.errstate(invalid="ignore"):
        shape_term = np.abs(c[..., 1:] - c_foot[1:]) @ scale[1:]
        cost = weights.alpha_f * fit.residual + shape_term
    return np.where(valid, cost, np.inf)


def terrain_cost(
    elevation: np.ndarray,
    foot: FootShape,
    resolution: float = 0.02,
    weights: CostWeights | None = None,
    normalisers: CostNormalisers | None = None,
) -> np.ndarray:
    """The terrain term ``J_e`` (eq. 6) of every candidate cell, without kinematics.

    Parameters
    ----------
    elevation : ndarray, shape (sx, sy)
        Heights [m], axis 0 = x; NaN = missing.
    foot : FootShape
        The foot ``(C_p, C_r)`` and its footprint.
    resolution : float
        Cell size [m].
    weights : CostWeights, optional
        Eq. 6's scaling coefficients; paper values by default.
    normalisers : CostNormalisers, optional
        The ranges ``c_max - c_min``; :class:`CostNormalisers`' documented defaults when None.

    Returns
    -------
    ndarray, shape (sx, sy), float64
        ``J_e``; ``inf`` where the footprint touches a missing cell. Never NaN.

    Raises
    ------
    ValueError
        For a map that is not one (:func:`replicate.maps.check_elevation`) or whose heights are
        implausible for a hip-centred map in metres (beyond +-2 m: millimetres, or a world
        frame; :func:`replicate.maps.check_heights`).
    """
    check_heights(elevation)
    return cost_from_fit(fit_terrain(elevation, foot, resolution), foot, weights, normalisers)


def smooth_cost(
    cost: np.ndarray, size: int = 5, infeasible_cost: float | None = None
) -> np.ndarray:
    """The paper's ``size x size`` moving average of a cost map (Sec. IV-A, before eq. 9's argmin).

    Infeasible cells (``inf`` or NaN) stay ``inf``. In the average they count as
    ``infeasible_cost`` (default: the map's largest finite cost, as the network's top class does
    in the paper), so a cell next to an infeasible one is penalised, not hidden. Borders repeat
    the edge values, like the cost itself.

    Parameters
    ----------
    cost : ndarray, shape (sx, sy)
    size : int
        Odd window size in cells (5 in the paper).
    infeasible_cost : float, optional
        Finite stand-in for infeasible cells inside the average.
    """
    cost = np.asarray(cost, dtype=np.float64)
    if cost.ndim != 2 or cost.size == 0:
        raise ValueError(f"cost must be a non-empty 2-D map, got shape {cost.shape}")
    if not isinstance(size, int | np.integer) or size < 1 or size % 2 == 0:
        raise ValueError(f"size must be a positive odd number of cells, got {size!r}")
    infeasible = ~np.isfinite(cost)
    if infeasible.all():
        return np.full_like(cost, np.inf)
    if infeasible_cost is None:
        infeasible_cost = float(cost[~infeasible].max())
    elif not math.isfinite(infeasible_cost):
        raise ValueError(f"infeasible_cost must be finite, got {infeasible_cost!r}")
    filled = np.where(infeasible, infeasible_cost, cost)
    smoothed = uniform_filter(filled, size=size, mode="nearest")
    smoothed[infeasible] = np.inf
    return smoothed


def check_alpha_d(alpha_d: float) -> float:
    """Eq. 2's weight ``alpha_d`` [classes per metre], or ``ValueError`` unless finite and >= 0."""
    number = isinstance(alpha_d, int | float | np.integer | np.floating)
    if not number or isinstance(alpha_d, bool) or not math.isfinite(alpha_d) or alpha_d < 0:
        raise ValueError(f"alpha_d must be finite and >= 0 classes per metre, got {alpha_d!r}")
    return float(alpha_d)


def distance_cost(
    shape: tuple[int, int],
    nominal: tuple[int, int],
    alpha_d: float = ALPHA_D,
    resolution: float = 0.02,
) -> np.ndarray:
    """``alpha_d J_d = alpha_d |p - p_n|`` (eq. 2) over a map of ``shape`` cells, distances in m."""
    i, j = check_nominal(shape, nominal)
    return _distance_cost(
        (int(shape[0]), int(shape[1])), (i, j), float(alpha_d), check_resolution(resolution)
    ).copy()


@functools.lru_cache(maxsize=64)
def _distance_cost(
    shape: tuple[int, int], nominal: tuple[int, int], alpha_d: float, resolution: float
) -> np.ndarray:
    """:func:`distance_cost` (cached per map geometry and nominal cell, read-only)."""
    di = (np.arange(shape[0]) - nominal[0])[:, None]
    dj = (np.arange(shape[1]) - nominal[1])[None, :]
    cost = alpha_d * resolution * np.hypot(di, dj)
    cost.setflags(write=False)
    return cost


def check_nominal(shape: tuple[int, int], nominal: tuple[int, int]) -> tuple[int, int]:
    """The nominal foothold as a cell index inside a map of ``shape``, or ``ValueError``."""
    try:
        i, j = nominal
    except (TypeError, ValueError):
        raise ValueError(f"nominal must be a cell index (i, j), got {nominal!r}") from None
    if not all(isinstance(v, int | np.integer) for v in (i, j)):
        raise ValueError(f"nominal must be integer cell indices, got {nominal!r}")
    if not (0 <= i < shape[0] and 0 <= j < shape[1]):
        raise ValueError(f"nominal {(int(i), int(j))} lies outside the {shape[0]} x {shape[1]} map")
    return int(i), int(j)


def foothold_total(
    cost: np.ndarray,
    nominal: tuple[int, int],
    alpha_d: float = ALPHA_D,
    resolution: float = 0.02,
    smoothing: int = SMOOTHING,
) -> np.ndarray:
    """The objective of eq. 1 over a map: ``J(p) + alpha_d |p - p_n|`` (eqs. 2, 9), with ``J``
    the cost map averaged over ``smoothing`` x ``smoothing`` cells (:func:`smooth_cost`; 1 = as
    given). ``inf`` where the cost is inf or NaN. Every planner and the regret study use it.

    ``cost``'s units set the meaning of ``alpha_d``: the planners hand it the fractional class
    index (:meth:`replicate.rebalance.ClassTable.fractional_classes`), on which the paper's 35 is
    35 classes per metre, added to the class index directly.
    """
    cost = np.asarray(cost, dtype=np.float64)
    if cost.ndim != 2 or cost.size == 0:
        raise ValueError(f"cost must be a non-empty 2-D map, got shape {cost.shape}")
    if not math.isfinite(alpha_d) or alpha_d < 0:
        raise ValueError(f"alpha_d must be finite and >= 0, got {alpha_d!r}")
    if smoothing == 1:
        smoothed = np.where(np.isfinite(cost), cost, np.inf)
    else:
        smoothed = smooth_cost(cost, smoothing)
    i, j = check_nominal(cost.shape, nominal)
    return smoothed + _distance_cost(
        cost.shape, (i, j), float(alpha_d), check_resolution(resolution)
    )


def argmin_cell(total: np.ndarray) -> tuple[int, int] | None:
    """The cell of the smallest finite value of ``total`` (ties: the lowest flat index), or
    ``None`` when no cell is finite."""
    if not np.isfinite(total).any():
        return None
    return divmod(int(np.argmin(total)), total.shape[1])


def select_foothold(
    cost: np.ndarray,
    nominal: tuple[int, int],
    *,
    alpha_d: float,
    resolution: float = 0.02,
    smoothing: int = 1,
) -> tuple[int, int]:
    """The optimal foothold ``argmin_p J(p) + alpha_d |p - p_n|`` (eqs. 1, 2, 9) of
    :func:`foothold_total`, as the cell ``(i, j)`` of ``cost`` (axis 0 = x); ``smoothing``
    defaults to 1 (``cost`` is already smoothed).

    ``alpha_d`` has no default: it is in the cost map's units per metre of distance from the
    nominal, and a weight for one scale is meaningless on another. On the planners' scale, the
    fractional class index, the paper's 35 is 35 classes per metre (:data:`ALPHA_D`); on raw
    ``J_e`` (eq. 6, of order 0.1-1 on terrain) a weight of that order per metre, e.g. the 0.15 /m
    of notebook 01 (``Profile.alpha_d_terrain``). 35 on raw ``J_e`` would return the nominal
    almost always.

    Raises
    ------
    NoFeasibleFoothold
        When no cell of ``cost`` is finite.
    """
    index = argmin_cell(
        foothold_total(cost, nominal, check_alpha_d(alpha_d), resolution, smoothing)
    )
    if index is None:
        raise NoFeasibleFoothold("no feasible cell in the cost map: every cell is inf or NaN")
    return index
