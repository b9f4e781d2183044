"""The point-contact baseline planner of docs/design.md (free_gait / traversability estimation):
smoothing, PCA normals, slope and roughness score, spiral search for the first disc wholly
traversable. It ignores the foot shape, as the paper's baseline does (Sec. VI)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from replicate.cost import ALPHA_D, SMOOTHING, NoFeasibleFoothold, check_nominal
from replicate.foot import FootShape
from replicate.kinematics import leg_kinematics
from replicate.kinematics.model import check_leg
from replicate.maps import cell_position, check_elevation, check_heights, grid, infeasible_reason
from replicate.planner.common import FootholdChoice, _Planner

__all__ = ["BaselineConfig", "BaselinePlanner", "smallest_eigenvector"]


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
