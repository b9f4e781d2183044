"""Leg-terrain and body collisions: the collision-free set C_free of eq. 3.

A leg's collision shapes are read from the URDF through Pinocchio's collision model: the HFE and
KFE drives and the knee (cylinders), the thigh (a box) and the shank tube (a cylinder), each
reduced to points along its axis (at most 2 cm apart) with a radius (the cylinder's radius, or a
box's larger half-width across its long axis). At a candidate's IK configuration a point collides
when it lies less than its radius above the terrain under it; the terrain under a point is the
highest map cell within its radius (a max filter), so a link next to a wall is caught. Points of
the shank tube within reach of the foot sphere are dropped: the foot touching the terrain is the
contact, not a collision. Map cells outside the map repeat the edge (as the terrain cost does);
NaN cells are treated as no obstacle here (their footholds are infeasible anyway).

A foothold under the body is a collision too: inside the bounding rectangle of the base's
collision shapes (box, drive cylinders, faces) projected on the ground, grown by the foot sphere's
radius.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from replicate.kinematics.model import LegKinematics, collision_model, leg_kinematics
from replicate.maps import position_cells

#: Largest spacing of collision points along a link [m].
POINT_SPACING = 0.02
#: Extra clearance between a shank point and the foot sphere before the point counts [m].
FOOT_CLEARANCE = 0.005


@dataclass(frozen=True)
class LegCollisionPoints:
    """Collision points of one leg, in the frames of the joints they move with, sorted by joint."""

    joint: np.ndarray  # (K,) 0, 1, 2: HAA, HFE or KFE frame the point is attached to
    local: np.ndarray  # (K, 3) positions in that joint's frame [m]
    radius: np.ndarray  # (K,) [m]

    @property
    def slices(self) -> list[tuple[int, int]]:
        """``(start, stop)`` of each joint's points."""
        bounds = np.searchsorted(self.joint, [0, 1, 2, 3])
        return [(int(bounds[k]), int(bounds[k + 1])) for k in range(3)]


def _axis_points(placement, geometry) -> tuple[np.ndarray, float] | None:
    """Points along a primitive's long axis and its radius, in the parent joint's frame."""
    name = type(geometry).__name__
    rotation, centre = np.array(placement.rotation), np.array(placement.translation)
    if name == "Cylinder":
        axis, half, radius = rotation[:, 2], float(geometry.halfLength), float(geometry.radius)
    elif name == "Box":
        halves = np.array(geometry.halfSide)
        k = int(np.argmax(halves))
        axis, half = rotation[:, k], float(halves[k])
        radius = float(np.delete(halves, k).max())
    else:
        return None
    n = max(2, int(np.ceil(2 * half / POINT_SPACING)) + 1)
    s = np.linspace(-half, half, n)
    return centre + s[:, None] * axis, radius


def max_filters(heights: np.ndarray, radii: np.ndarray) -> list[np.ndarray]:
    """Max filters of ``heights`` over (2 r + 1)^2 windows for each ``r`` in ascending ``radii``
    (cells), edges repeated: one 3 x 3 step per extra cell, each two shifted maxima per axis."""
    out, current, done = [], heights, 0
    for r in radii:
        for _ in range(int(r) - done):
            padded = np.pad(current, 1, mode="edge")
            rows = np.maximum(np.maximum(padded[:-2], padded[1:-1]), padded[2:])
            current = np.maximum(np.maximum(rows[:, :-2], rows[:, 1:-1]), rows[:, 2:])
        done = int(r)
        out.append(current)
    return out


@functools.lru_cache(maxsize=4)
def leg_collision_points(leg: str) -> LegCollisionPoints:
    """The collision points of ``leg`` (cached), foot sphere and its neighbourhood excluded."""
    kin = leg_kinematics(leg)
    centre, sphere_radius = kin.foot_sphere_in_kfe()
    joints, points, radii = [], [], []
    for obj in collision_model().geometryObjects:
        if obj.parentJoint not in kin.joint_ids or type(obj.geometry).__name__ == "Sphere":
            continue
        sampled = _axis_points(obj.placement, obj.geometry)
        if sampled is None:
            continue
        local, radius = sampled
        k = kin.joint_ids.index(obj.parentJoint)
        if k == 2:  # moves with the foot sphere: drop what the foot's own contact would touch
            far = np.linalg.norm(local - centre, axis=1) > sphere_radius + radius + FOOT_CLEARANCE
            local = local[far]
        joints.append(np.full(len(local), k))
        points.append(local)
        radii.append(np.full(len(local), radius))
    joint = np.concatenate(joints)
    order = np.argsort(joint, kind="stable")
    return LegCollisionPoints(
        joint=joint[order],
        local=np.concatenate(points)[order],
        radius=np.concatenate(radii)[order],
    )


def leg_terrain_collision(
    kin: LegKinematics,
    q: np.ndarray,
    elevation: np.ndarray,
    resolution: float,
) -> np.ndarray:
    """Whether the leg at ``q (N, 3)`` hits the terrain of a map centred on its hip, ``(N,)``."""
    points = leg_collision_points(kin.leg)
    sx, sy = elevation.shape
    heights = np.where(np.isnan(elevation), -np.inf, elevation)
    cells = np.ceil(points.radius / resolution - 1e-9).astype(int)
    filter_cells, filter_index = np.unique(cells, return_inverse=True)
    # One max-filtered terrain per distinct radius (in cells), stacked for a single lookup.
    stack = np.stack(max_filters(heights, filter_cells)).ravel()
    highest = float(stack.max())
    hit = np.zeros(len(q), dtype=bool)
    for joint, (rotation, translation) in enumerate(kin.joint_frames(q)):
        lo, hi = points.slices[joint]
        if lo == hi:
            continue
        local = points.local[lo:hi]  # (m, 3)
        radius = points.radius[lo:hi]
        # Heights first: only points lower than the highest terrain plus their radius can hit.
        z = rotation[:, 2, :] @ local.T + translation[:, 2:3] - kin.hip[2]  # (N, m)
        n_idx, k_idx = np.nonzero(z - radius < highest)
        if not len(n_idx):
            continue
        xy = np.einsum("pab,pb->pa", rotation[n_idx, :2, :], local[k_idx]) + translation[n_idx, :2]
        i, j = position_cells(xy[:, 0], xy[:, 1], (sx, sy), resolution, tuple(kin.hip[:2]))
        terrain = stack[(filter_index[lo + k_idx] * sx + i) * sy + j]
        below = z[n_idx, k_idx] - radius[k_idx] < terrain
        hit[n_idx[below]] = True
    return hit


@functools.lru_cache(maxsize=1)
def body_footprint() -> np.ndarray:
    """The body's ground footprint ``(x0, x1, y0, y1)`` [m] in the base frame.

    The bounding rectangle of the ground projections of the base's collision shapes (box, drive
    cylinders, faces): the collision model leaves gaps between the shapes that the real shell
    does not have.
    """
    rects = _base_rectangles()
    return np.array([rects[:, 0].min(), rects[:, 1].max(), rects[:, 2].min(), rects[:, 3].max()])


def _base_rectangles() -> np.ndarray:
    """Ground projections of the base's collision shapes, ``(M, 4)`` as (x0, x1, y0, y1) [m]."""
    base_joint = 0  # fixed-base model: the base is the universe
    rects = []
    for obj in collision_model().geometryObjects:
        if obj.parentJoint != base_joint:
            continue
        rotation, centre = np.array(obj.placement.rotation), np.array(obj.placement.translation)
        name = type(obj.geometry).__name__
        if name == "Box":
            extent = np.abs(rotation) @ np.array(obj.geometry.halfSide)
        elif name == "Cylinder":
            axis = rotation[:, 2]
            r, h = float(obj.geometry.radius), float(obj.geometry.halfLength)
            extent = np.abs(axis) * h + r * np.sqrt(np.clip(1 - axis**2, 0, 1))
        elif name == "Sphere":
            extent = np.full(3, float(obj.geometry.radius))
        else:
            continue
        rects.append(
            [
                centre[0] - extent[0],
                centre[0] + extent[0],
                centre[1] - extent[1],
                centre[1] + extent[1],
            ]
        )
    return np.array(rects)


def under_body(kin: LegKinematics, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Whether hip-frame footholds ``(x, y)`` lie under the body (grown by the foot's radius)."""
    _, radius = kin.foot_sphere_in_kfe()
    bx, by = x + kin.hip[0], y + kin.hip[1]
    x0, x1, y0, y1 = body_footprint()
    return (bx >= x0 - radius) & (bx <= x1 + radius) & (by >= y0 - radius) & (by <= y1 + radius)
