"""The kinematic term J_K of eq. 3 on a hip-centred elevation map.

Each cell's foothold is ``(cell x, cell y, terrain height)`` in the hip frame (heights relative to
the hip, docs/conventions.md); the FOOT frame is ``contact_offset`` (7.5 mm) up, as for a vertical
shank. Then

    J_K = inf                      outside the workspace (IK out of reach or limits), in collision
                                   (leg-terrain or self-collision), or on a missing (NaN) cell;
    J_K = exp(-K_M / margin_scale) otherwise.

The paper's eq. 3 writes J_K = K_M inside the workspace, but a margin is a reward: a foothold far
from the workspace border must be cheaper. We use a decreasing, bounded function: 1 at the border,
exp(-1) = 0.37 at ``margin_scale`` = 2 cm inside, 0.08 at 5 cm, 0.007 at 10 cm (the standing foot
has about 11 cm). The paper's stated purpose of the term is to avoid non-feasible footholds, so it
acts only near the border, with a decay length twice the margin field's 1 cm voxels. A longer
decay turns it into a pull towards the workspace centre: with 5 cm (our first choice) it outweighs
the distance term at every step down, and the planners stopped at the first 2-4 cm step of the
platform in 13 to 15 of 15 walks (docs/deviations.md, "Kinematic cost").
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from replicate.kinematics.collision import leg_terrain_collision, self_collision
from replicate.kinematics.model import check_leg, leg_kinematics
from replicate.kinematics.workspace import workspace_grid
from replicate.maps import check_elevation, check_resolution, grid

__all__ = [
    "MARGIN_SCALE",
    "KinematicTerms",
    "infeasible_shares",
    "kinematic_cost",
    "kinematic_terms",
]

MARGIN_SCALE = 0.02  # [m] length over which the kinematic cost decays


@dataclass(frozen=True)
class KinematicTerms:
    """Per-cell kinematic quantities of a hip-centred map, each ``(sx, sy)``."""

    margin: np.ndarray  # K_M [m] on reachable cells, NaN elsewhere
    reachable: np.ndarray  # IK within reach and joint limits
    leg_collision: np.ndarray  # a leg link below the terrain
    self_collision: np.ndarray  # the leg hits the base or another (standing) leg
    missing: np.ndarray  # NaN terrain cell
    q: np.ndarray  # (sx, sy, 3) IK configuration [rad], NaN where unreachable

    @property
    def feasible(self) -> np.ndarray:
        return self.reachable & ~self.leg_collision & ~self.self_collision & ~self.missing

    def cost(self, margin_scale: float = MARGIN_SCALE) -> np.ndarray:
        """J_K (eq. 3): ``exp(-K_M / margin_scale)`` where feasible, ``inf`` elsewhere."""
        if not math.isfinite(margin_scale) or margin_scale <= 0:
            raise ValueError(f"margin_scale must be a positive length, got {margin_scale!r}")
        margin = np.nan_to_num(self.margin, nan=0.0)
        return np.where(self.feasible, np.exp(-np.maximum(margin, 0.0) / margin_scale), np.inf)

    def reasons(self) -> dict[str, np.ndarray]:
        """One reason per infeasible cell, first that applies: missing data, outside the
        workspace, self-collision, leg-terrain collision."""
        outside = ~self.reachable & ~self.missing
        body = self.self_collision & self.reachable & ~self.missing
        leg = self.leg_collision & self.reachable & ~self.self_collision & ~self.missing
        return {
            "missing": self.missing,
            "outside_workspace": outside,
            "self_collision": body,
            "leg_collision": leg,
        }


@functools.lru_cache(maxsize=16)
def _cells(shape: tuple[int, int], resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """The cells' centres ``(x, y)`` ``(sx * sy, 2)`` [m] (row-major) and ``x^2 + y^2``
    ``(sx * sy,)`` (cached per map geometry, read-only)."""
    x, y = grid(shape, resolution)
    xy = np.stack([x.ravel(), y.ravel()], axis=1)
    xy2 = np.sum(xy**2, axis=1)
    for array in (xy, xy2):
        array.setflags(write=False)
    return xy, xy2


def kinematic_terms(
    elevation: np.ndarray, leg: str = "LF", resolution: float = 0.02
) -> KinematicTerms:
    """Workspace margin, reachability and collisions of every cell's foothold (eqs. 3, 4)."""
    kin = leg_kinematics(check_leg(leg))
    resolution = check_resolution(resolution)
    elevation = check_elevation(elevation)
    shape = elevation.shape
    missing = np.isnan(elevation)
    z = np.where(missing, 0.0, elevation).ravel() + kin.contact_offset  # FOOT, hip-relative
    xy, xy2 = _cells(shape, resolution)
    targets = np.empty((len(z), 3))  # base frame
    targets[:, :2] = kin.hip[:2] + xy
    targets[:, 2] = kin.hip[2] + z
    # IK only within the leg's reach from the hip (a bound with millimetres to spare, so the
    # rounding of the hip-relative form never matters): the rest is outside anyway.
    near = np.flatnonzero(xy2 + z**2 <= kin.max_reach**2)
    q = np.full((len(targets), 3), np.nan)
    reachable = np.zeros(len(targets), dtype=bool)
    if len(near):
        q[near], reachable[near] = kin.inverse(targets[near])
    margin = np.full(len(targets), np.nan)  # only reachable cells need it (others are inf)
    if reachable.any():
        margin[reachable] = workspace_grid().margin(kin.to_reference(targets[reachable] - kin.hip))
    # Collisions are checked where they can matter: reachable footholds on mapped cells.
    check = reachable & ~missing.ravel()
    leg_hit = np.zeros(len(targets), dtype=bool)
    self_hit = np.zeros(len(targets), dtype=bool)
    if check.any():
        # One forward kinematics for both checks; a leg-terrain collision counts only where the
        # leg does not hit the body (reasons() gives each infeasible cell one reason).
        checked = q[check]
        frames = kin.joint_frames(checked)
        body = self_collision(kin, checked, frames)
        self_hit[check] = body
        leg_hit[check] = leg_terrain_collision(kin, checked, elevation, resolution, frames) & ~body
    return KinematicTerms(
        margin=np.where(missing, np.nan, margin.reshape(shape)),
        reachable=reachable.reshape(shape) & ~missing,
        leg_collision=leg_hit.reshape(shape),
        self_collision=self_hit.reshape(shape),
        missing=missing,
        q=q.reshape(*shape, 3),
    )


def kinematic_cost(
    elevation: np.ndarray,
    leg: str = "LF",
    resolution: float = 0.02,
    margin_scale: float = MARGIN_SCALE,
) -> np.ndarray:
    """J_K (eq. 3) of every cell of a hip-centred map, ``(sx, sy)``; ``inf`` where infeasible.

    Parameters
    ----------
    elevation : ndarray, shape (sx, sy)
        Terrain heights relative to the hip [m]; axis 0 = x; NaN = missing.
    leg : {"LF", "RF", "LH", "RH"}
        The moving leg; the map is centred on its hip.
    resolution : float
        Cell size [m].
    margin_scale : float
        Decay length of ``exp(-K_M / margin_scale)`` [m].
    """
    return kinematic_terms(elevation, leg, resolution).cost(margin_scale)


def infeasible_shares(patches: np.ndarray, leg: str, resolution: float) -> dict[str, float]:
    """The share of all cells of ``patches (N, sx, sy)`` that are infeasible for each reason of
    :meth:`KinematicTerms.reasons` (missing data, outside the workspace, self-collision,
    leg-terrain collision), and in all (``"infeasible"``)."""
    totals: dict[str, float] = {}
    for patch in patches:
        terms = kinematic_terms(np.asarray(patch, np.float32), leg, resolution)
        for reason, mask in terms.reasons().items():
            totals[reason] = totals.get(reason, 0.0) + float(mask.sum())
        totals["infeasible"] = totals.get("infeasible", 0.0) + float((~terms.feasible).sum())
    cells = max(np.size(patches), 1)
    return {reason: count / cells for reason, count in totals.items()}
