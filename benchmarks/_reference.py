"""Today's oracle before the second latency pass of issue #17, kept for the benchmarks as the
reference measured in the same run: J_K with the self-collision broad phase on every
configuration and a Python loop over the collision objects in its narrow phase, the terrain check
on every point of every joint, per-step edge padding in the max filters, and the forward
kinematics that multiplies the HAA joint by the identity. Not used by the package; the tests
compare the package with results recorded from the code before it
(``tests/expectations/planners.npz``).
"""

from __future__ import annotations

import functools

import numpy as np

from replicate.cost import CostWeights, cost_from_fit, fit_terrain
from replicate.foot import FLAT, FootShape
from replicate.kinematics.collision_points import leg_collision_points
from replicate.kinematics.cost import KinematicTerms
from replicate.kinematics.model import LegKinematics, check_leg, leg_kinematics
from replicate.kinematics.self_collision import (
    _BROAD_SLACK,
    _point_groups,
    primitive_distance,
    self_collision_obstacles,
)
from replicate.kinematics.terrain_collision import _nonzero
from replicate.kinematics.workspace import workspace_grid
from replicate.maps import check_elevation, check_resolution, edge_pad, grid, position_cells
from replicate.planner import OraclePlanner


def joint_frames_reference(
    kin: LegKinematics, q: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray]]:
    """World (base) placements ``(R (N, 3, 3), t (N, 3))`` of the HAA, HFE and KFE joints."""
    chain, n = kin._chain, len(q)
    frames = []
    rotation = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    translation = np.zeros((n, 3))
    for k in range(3):
        translation = translation + (rotation.reshape(3 * n, 3) @ chain.translations[k]).reshape(
            n, 3
        )
        fixed = (rotation.reshape(3 * n, 3) @ chain.rotations[k]).reshape(n, 3, 3)
        k1, k2 = kin._skew[k]
        s, c = np.sin(q[:, k])[:, None, None], np.cos(q[:, k])[:, None, None]
        flat = fixed.reshape(3 * n, 3)
        rotation = (
            fixed + s * (flat @ k1).reshape(n, 3, 3) + (1.0 - c) * (flat @ k2).reshape(n, 3, 3)
        )
        frames.append((rotation, translation))
    return frames


def max_filters_reference(heights: np.ndarray, radii: np.ndarray) -> list[np.ndarray]:
    """Max filters of ``heights`` over (2 r + 1)^2 windows for each ``r`` in ascending ``radii``
    (cells), edges repeated: one 3 x 3 step per extra cell, each two shifted maxima per axis."""
    out, current, done = [], heights, 0
    for r in radii:
        for _ in range(int(r) - done):
            padded = edge_pad(current, 1)
            rows = np.maximum(np.maximum(padded[:-2], padded[1:-1]), padded[2:])
            current = np.maximum(np.maximum(rows[:, :-2], rows[:, 1:-1]), rows[:, 2:])
        done = int(r)
        out.append(current)
    return out


def leg_terrain_collision_reference(
    kin: LegKinematics,
    q: np.ndarray,
    elevation: np.ndarray,
    resolution: float,
    frames: list[tuple[np.ndarray, np.ndarray]] | None = None,
) -> np.ndarray:
    """Whether the leg at ``q (N, 3)`` hits the terrain of a map centred on its hip, ``(N,)``;
    ``frames``: ``kin.joint_frames(q)`` when the caller has them already."""
    points = leg_collision_points(kin.leg)
    sx, sy = elevation.shape
    heights = np.where(np.isnan(elevation), -np.inf, elevation)
    cells = np.ceil(points.radius / resolution - 1e-9).astype(int)
    filter_cells, filter_index = np.unique(cells, return_inverse=True)
    # One max-filtered terrain per distinct radius (in cells), stacked for a single lookup.
    stack = np.stack(max_filters_reference(heights, filter_cells)).ravel()
    highest = float(stack.max())
    hit = np.zeros(len(q), dtype=bool)
    frames = joint_frames_reference(kin, q) if frames is None else frames
    for joint, (rotation, translation) in enumerate(frames):
        lo, hi = points.slices[joint]
        if lo == hi:
            continue
        local = points.local[lo:hi]  # (m, 3)
        radius = points.radius[lo:hi]
        # Heights first: only points lower than the highest terrain plus their radius can hit.
        z = rotation[:, 2, :] @ local.T + translation[:, 2:3] - kin.hip[2]  # (N, m)
        n_idx, k_idx = _nonzero(z - radius < highest)
        if not len(n_idx):
            continue
        xy = np.einsum("pab,pb->pa", rotation[n_idx, :2, :], local[k_idx]) + translation[n_idx, :2]
        i, j = position_cells(xy[:, 0], xy[:, 1], (sx, sy), resolution, tuple(kin.hip[:2]))
        terrain = stack[(filter_index[lo + k_idx] * sx + i) * sy + j]
        below = z[n_idx, k_idx] - radius[k_idx] < terrain
        hit[n_idx[below]] = True
    return hit


BOX, CYLINDER, SPHERE = 0, 1, 2


def self_collision_reference(
    kin: LegKinematics,
    q: np.ndarray,
    frames: list[tuple[np.ndarray, np.ndarray]] | None = None,
) -> np.ndarray:
    """Whether the leg at ``q (N, 3)`` intersects the base or the other legs (standing), ``(N,)``:
    a collision point of the leg closer to an enabled obstacle than its radius.

    Bounding spheres prune the work: each collision object's points against each obstacle's
    sphere first (all objects of a joint in one product), the exact primitive distance only for
    the points of the pairs that pass. ``frames``: ``kin.joint_frames(q)`` when the caller has
    them already (the kinematic cost shares them with the terrain check).
    """
    points = leg_collision_points(kin.leg, terrain=False)
    obstacles = self_collision_obstacles(kin.leg)
    hit = np.zeros(len(q), dtype=bool)
    if not len(q) or not len(obstacles.names):
        return hit
    frames = joint_frames_reference(kin, q) if frames is None else frames
    for joint, groups, centres, reach2 in _broad_phase_reference(kin.leg):
        rotation, translation = frames[joint]
        # (N, G, 3) group centres in the base frame, then (N, G, M) squared distances to the
        # obstacles' centres, as |c|^2 - 2 c.o + |o|^2 (BLAS products); the reach carries a slack
        # far above that form's rounding, so a pair is never pruned by it, only checked exactly.
        n = len(rotation)
        middle = (rotation.reshape(3 * n, 3) @ centres.T).reshape(n, 3, -1).transpose(0, 2, 1)
        middle = middle + translation[:, None]
        d2 = np.einsum("nga,nga->ng", middle, middle)[:, :, None] - 2.0 * (
            middle @ obstacles.centre.T
        )
        close = d2 < reach2
        if not close.any():
            continue
        for g, index in enumerate(groups):
            rows, m = _nonzero(close[:, g])
            if not len(rows):
                continue
            world = (
                np.einsum("pab,kb->pka", rotation[rows], points.local[index])
                + translation[rows, None]
            )
            diff = world - obstacles.centre[m, None]  # (P, k, 3)
            frame = np.einsum("pka,pab->pkb", diff, obstacles.rotation[m])
            k = len(index)
            kinds, sizes = np.repeat(obstacles.kind[m], k), np.repeat(obstacles.size[m], k, axis=0)
            d = primitive_distance(frame.reshape(-1, 3), kinds, sizes).reshape(-1, k)
            touching = (d < points.radius[index]) & obstacles.enabled[index][:, m].T
            hit[rows[touching.any(axis=1)]] = True
    return hit


@functools.lru_cache(maxsize=4)
def _broad_phase_reference(leg: str) -> list[tuple[int, list[np.ndarray], np.ndarray, np.ndarray]]:
    """Per joint: its collision objects' point indices, their bounding-sphere centres ``(G, 3)``
    and the squared reach ``(G, M)`` to each obstacle (``-inf`` where no pair is enabled, so that
    the sphere test fails), for :func:`self_collision` (cached per leg)."""
    obstacles = self_collision_obstacles(leg)
    by_joint: dict[int, list] = {}
    for joint, index, centre, extent in _point_groups(leg):
        enabled = obstacles.enabled[index].any(axis=0)  # (M,)
        if not enabled.any():
            continue
        reach = obstacles.bound + extent + _BROAD_SLACK
        # less |o|^2, which the broad phase leaves out of its squared distances
        reach2 = np.where(enabled, reach**2 - np.sum(obstacles.centre**2, axis=1), -np.inf)
        by_joint.setdefault(joint, []).append((index, centre, reach2))
    return [
        (
            joint,
            [index for index, _, _ in rows],
            np.array([centre for _, centre, _ in rows]),
            np.array([reach2 for _, _, reach2 in rows]),
        )
        for joint, rows in sorted(by_joint.items())
    ]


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
    near = np.flatnonzero(np.sum((targets - kin.hip) ** 2, axis=1) <= kin.max_reach**2)
    q = np.full((len(targets), 3), np.nan)
    reachable = np.zeros(len(targets), dtype=bool)
    if len(near):
        q[near], reachable[near] = kin.inverse(targets[near])
    margin = np.full(len(targets), np.nan)
    if reachable.any():
        margin[reachable] = workspace_grid().margin(kin.to_reference(targets[reachable] - kin.hip))
    check = reachable & ~missing.ravel()
    leg_hit = np.zeros(len(targets), dtype=bool)
    self_hit = np.zeros(len(targets), dtype=bool)
    if check.any():
        frames = joint_frames_reference(kin, q[check])
        self_hit[check] = self_collision_reference(kin, q[check], frames)
        free = ~self_hit[check]
        terrain = check & ~self_hit
        rows = frames if free.all() else [(r[free], t[free]) for r, t in frames]
        leg_hit[terrain] = leg_terrain_collision_reference(
            kin, q[terrain], elevation, resolution, rows
        )
    return KinematicTerms(
        margin=np.where(missing, np.nan, margin.reshape(shape)),
        reachable=reachable.reshape(shape) & ~missing,
        leg_collision=leg_hit.reshape(shape),
        self_collision=self_hit.reshape(shape),
        missing=missing,
        q=q.reshape(*shape, 3),
    )


class ReferenceOracle(OraclePlanner):
    """:class:`~replicate.planner.OraclePlanner` on :func:`kinematic_terms_reference`: today's
    oracle (its level map; the class-index cost map follows from it as the oracle's does)."""

    def level_map(self, elevation: np.ndarray, foot: FootShape) -> np.ndarray:
        spec = self.spec
        j_k = kinematic_terms_reference(elevation, "LF", self.resolution).cost(spec.margin_scale)
        fit = fit_terrain(elevation, FLAT, self.resolution)
        j_e = cost_from_fit(fit, foot, CostWeights(), spec.normalisers)
        return spec.scale(spec.alpha_k * j_k + spec.alpha_e * j_e)
