"""Leg-terrain collisions (eq. 3's C_free): at a candidate's IK configuration a collision point
collides when it lies less than its radius above the terrain under it; the terrain under a point
is the highest map cell within its radius (a max filter), so a link next to a wall is caught. Map
cells outside the map repeat the edge (as the terrain cost does); NaN cells are treated as no
obstacle here (their footholds are infeasible anyway)."""

from __future__ import annotations

import functools

import numpy as np

from replicate.kinematics.collision_points import leg_collision_points
from replicate.kinematics.model import LegKinematics
from replicate.maps import edge_pad

__all__ = ["leg_terrain_collision", "max_filters"]


def _nonzero(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero`` of a 2-D mask, the same indices in the same (row-major) order, by a flat
    search: 3-6x faster than NumPy's 2-D ``nonzero`` on the (cells, points) masks here."""
    return np.divmod(np.flatnonzero(mask), mask.shape[1])


def max_filters(heights: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Max filters of ``heights (sx, sy)`` over (2 r + 1)^2 windows for each ``r`` in ascending
    ``radii`` (cells), edges repeated, stacked ``(len(radii), sx, sy)``: the map edge-padded once
    by the largest radius, then one 3 x 3 step per extra cell (two shifted maxima per axis), each
    step one cell narrower on every side."""
    sx, sy = heights.shape
    out = np.empty((len(radii), sx, sy), dtype=heights.dtype)
    largest = int(radii[-1]) if len(radii) else 0
    current, done = edge_pad(heights, largest), 0
    for f, r in enumerate(radii):
        for _ in range(int(r) - done):
            rows = np.maximum(np.maximum(current[:-2], current[1:-1]), current[2:])
            current = np.maximum(np.maximum(rows[:, :-2], rows[:, 1:-1]), rows[:, 2:])
        done = int(r)
        edge = largest - done
        out[f] = current[edge : edge + sx, edge : edge + sy]
    return out


@functools.lru_cache(maxsize=16)
def _terrain_tables(leg: str, resolution: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For :func:`leg_terrain_collision` (cached per leg and cell size): the distinct radii in
    cells ``(F,)`` (ascending), each point's filter ``(K,)``, and per joint how far below its
    joint's origin its points can reach, ``max |local| + radius`` ``(3,)`` [m]."""
    points = leg_collision_points(leg)
    cells = np.ceil(points.radius / resolution - 1e-9).astype(int)
    filter_cells, filter_index = np.unique(cells, return_inverse=True)
    depth = np.array(
        [
            float(np.max(np.linalg.norm(points.local[lo:hi], axis=1) + points.radius[lo:hi]))
            if hi > lo
            else -np.inf
            for lo, hi in points.slices
        ]
    )
    for array in (filter_cells, filter_index, depth):
        array.setflags(write=False)
    return filter_cells, filter_index, depth


def leg_terrain_collision(
    kin: LegKinematics,
    q: np.ndarray,
    elevation: np.ndarray,
    resolution: float,
    frames: list[tuple[np.ndarray, np.ndarray]] | None = None,
) -> np.ndarray:
    """Whether the leg at ``q (N, 3)`` hits the terrain of a map centred on its hip, ``(N,)``;
    ``frames``: ``kin.joint_frames(q)`` when the caller has them already.

    Heights first: only configurations whose joint origin lies less than its points' reach above
    the highest terrain (plus their radius) are looked at for that joint, and of those only the
    points lower than the highest terrain plus their radius; then the cells under those, one
    lookup in the stack of max-filtered terrains (one per distinct radius in cells). The joints
    are taken from the shank up, and a configuration already in collision is not looked at again
    (the answer is their union, so the order only saves work). When most points of a joint are
    low enough to matter (a wall or a step above the hip's reach), every point of the remaining
    configurations is looked up at once, which is cheaper than gathering the few that are not.
    """
    points = leg_collision_points(kin.leg)
    filter_cells, filter_index, depth = _terrain_tables(kin.leg, float(resolution))
    sx, sy = elevation.shape
    heights = np.where(np.isnan(elevation), -np.inf, elevation)
    stack = max_filters(heights, filter_cells).ravel()
    highest = float(stack.max())
    hit = np.zeros(len(q), dtype=bool)
    frames = kin.joint_frames(q) if frames is None else frames
    slices = points.slices
    for joint in (2, 1, 0):
        (rotation, translation), (lo, hi) = frames[joint], slices[joint]
        if lo == hi:
            continue
        # 1e-9 m: far above the rounding of z below, so that a row is never pruned by it
        reach = translation[:, 2] - kin.hip[2] - depth[joint] - 1e-9 < highest
        rows = np.flatnonzero(reach & ~hit)
        if not len(rows):
            continue
        local = points.local[lo:hi]  # (m, 3)
        radius = points.radius[lo:hi]
        if len(rows) < len(rotation):
            rotation, translation = rotation[rows], translation[rows]
        z = rotation[:, 2, :] @ local.T + translation[:, 2:3] - kin.hip[2]  # (n, m)
        clearance = z - radius
        low = clearance < highest
        if 3 * np.count_nonzero(low) > low.size:
            # base-frame x, y of every point (n, m), the same products as the z above
            x = rotation[:, 0, :] @ local.T + translation[:, 0:1]
            y = rotation[:, 1, :] @ local.T + translation[:, 1:2]
            cells = _stack_index(x, y, filter_index[lo:hi], (sx, sy), resolution, kin.hip)
            hit[rows] = np.any(clearance < stack[cells], axis=1)
            continue
        n_idx, k_idx = _nonzero(low)
        if not len(n_idx):
            continue
        xy = np.einsum("pab,pb->pa", rotation[n_idx, :2, :], local[k_idx]) + translation[n_idx, :2]
        cells = _stack_index(
            xy[:, 0], xy[:, 1], filter_index[lo + k_idx], (sx, sy), resolution, kin.hip
        )
        below = clearance[n_idx, k_idx] < stack[cells]
        hit[rows[n_idx[below]]] = True
    return hit


def _stack_index(
    x: np.ndarray,
    y: np.ndarray,
    filters: np.ndarray,
    shape: tuple[int, int],
    resolution: float,
    hip: np.ndarray,
) -> np.ndarray:
    """Flat indices into :func:`leg_terrain_collision`'s ravelled filter stack of base-frame
    points ``(x, y)`` over a map centred on ``hip``, each in its filter's layer: the cell of
    :func:`~replicate.maps.position_cells` (the same rounding and clipping), in one pass."""
    sx, sy = shape
    i = x / resolution
    i += (sx - 1) / 2 - hip[0] / resolution
    np.rint(i, out=i)
    np.minimum(np.maximum(i, 0, out=i), sx - 1, out=i)  # np.clip, without its overhead
    j = y / resolution
    j += (sy - 1) / 2 - hip[1] / resolution
    np.rint(j, out=j)
    np.minimum(np.maximum(j, 0, out=j), sy - 1, out=j)
    i += filters * sx
    i *= sy
    i += j
    return i.astype(np.intp)
