"""Today's implementations before issue #17 (the latency work), kept for the benchmarks as the
reference measured in the same run: J_K with a separate forward kinematics for each collision
check, the self-collision broad phase per collision object, ``np.pad`` and NumPy's 2-D
``nonzero``. Not used by the package; the
tests compare the package with results recorded from this code
(``tests/expectations/planners.npz``).
"""

from __future__ import annotations

import contextlib
import functools

import numpy as np

from replicate.cost import CostWeights, cost_from_fit, fit_terrain
from replicate.foot import FLAT, FootShape
from replicate.kinematics.collision import (
    _point_groups,
    leg_collision_points,
    leg_terrain_collision,
    primitive_distance,
    self_collision_obstacles,
)
from replicate.kinematics.cost import KinematicTerms
from replicate.kinematics.model import LegKinematics, check_leg, leg_kinematics
from replicate.kinematics.workspace import workspace_grid
from replicate.maps import check_elevation, check_resolution, grid
from replicate.planner import OraclePlanner


def self_collision_reference(kin: LegKinematics, q: np.ndarray) -> np.ndarray:
    """Whether the leg at ``q (N, 3)`` intersects the base or the other legs (standing), ``(N,)``:
    a collision point of the leg closer to an enabled obstacle than its radius.

    Bounding spheres prune the work: each collision object's points against each obstacle's
    sphere first, the exact primitive distance only for the points of the pairs that pass.
    """
    points = leg_collision_points(kin.leg, terrain=False)
    obstacles = self_collision_obstacles(kin.leg)
    hit = np.zeros(len(q), dtype=bool)
    if not len(q) or not len(obstacles.names):
        return hit
    frames = kin.joint_frames(q)
    for joint, index, centre, extent in _point_groups(kin.leg):
        enabled = obstacles.enabled[index]  # (k, M)
        candidates = np.flatnonzero(enabled.any(axis=0))
        if not len(candidates):
            continue
        rotation, translation = frames[joint]
        middle = rotation @ centre + translation  # (N, 3)
        to_obstacle = middle[:, None, :] - obstacles.centre[candidates]  # (N, m, 3)
        reach = obstacles.bound[candidates] + extent
        n, c = np.nonzero(np.einsum("nma,nma->nm", to_obstacle, to_obstacle) < reach**2)
        if not len(n):
            continue
        m = candidates[c]
        world = np.einsum("pab,kb->pka", rotation[n], points.local[index]) + translation[n, None]
        diff = world - obstacles.centre[m, None]  # (P, k, 3)
        frame = np.einsum("pka,pab->pkb", diff, obstacles.rotation[m])
        k = len(index)
        kinds, sizes = np.repeat(obstacles.kind[m], k), np.repeat(obstacles.size[m], k, axis=0)
        d = primitive_distance(frame.reshape(-1, 3), kinds, sizes).reshape(-1, k)
        touching = (d < points.radius[index]) & enabled[:, m].T
        hit[n[touching.any(axis=1)]] = True
    return hit


def kinematic_terms_reference(
    elevation: np.ndarray, leg: str = "LF", resolution: float = 0.02
) -> KinematicTerms:
    """Workspace margin, reachability and collisions of every cell's foothold (eqs. 3, 4)."""
    kin = leg_kinematics(check_leg(leg))
    resolution = check_resolution(resolution)
    elevation = check_elevation(elevation)
    shape = elevation.shape
    x, y = grid(shape, resolution)
    missing = np.isnan(elevation)
    z = np.where(missing, 0.0, elevation) + kin.contact_offset
    targets = kin.hip + np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)  # base frame
    # IK only within the leg's reach from the hip (exact bound): the rest is outside anyway.
    near = np.flatnonzero(np.sum((targets - kin.hip) ** 2, axis=1) <= kin.max_reach**2)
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
        self_hit[check] = self_collision_reference(kin, q[check])
        terrain = check & ~self_hit
        leg_hit[terrain] = leg_terrain_collision(kin, q[terrain], elevation, resolution)
    return KinematicTerms(
        margin=np.where(missing, np.nan, margin.reshape(shape)),
        reachable=reachable.reshape(shape) & ~missing,
        leg_collision=leg_hit.reshape(shape),
        self_collision=self_hit.reshape(shape),
        missing=missing,
        q=q.reshape(*shape, 3),
    )



@contextlib.contextmanager
def todays_helpers():
    """Today's helpers in the package's kernels for the duration: ``np.pad`` for the edge
    padding (terrain fit, max filters) and NumPy's 2-D ``nonzero`` (collision checks)."""
    import replicate.cost
    import replicate.kinematics.collision as collision

    saved = replicate.cost.edge_pad, collision.edge_pad, collision._nonzero
    pad = functools.partial(np.pad, mode="edge")
    replicate.cost.edge_pad, collision.edge_pad, collision._nonzero = pad, pad, np.nonzero
    try:
        yield
    finally:
        replicate.cost.edge_pad, collision.edge_pad, collision._nonzero = saved


class ReferenceOracle(OraclePlanner):
    """:class:`~replicate.planner.OraclePlanner` on :func:`kinematic_terms_reference` and
    :func:`todays_helpers`: today's oracle."""

    def cost_map(self, elevation: np.ndarray, foot: FootShape) -> np.ndarray:
        with todays_helpers():
            return self._cost_map(elevation, foot)

    def _cost_map(self, elevation: np.ndarray, foot: FootShape) -> np.ndarray:
        spec = self.spec
        j_k = kinematic_terms_reference(elevation, "LF", self.resolution).cost(spec.margin_scale)
        fit = fit_terrain(elevation, FLAT, self.resolution)
        j_e = cost_from_fit(fit, foot, CostWeights(), spec.normalisers)
        return spec.scale(spec.alpha_k * j_k + spec.alpha_e * j_e)
