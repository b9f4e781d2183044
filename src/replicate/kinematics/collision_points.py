"""A leg's collision shapes as points (for eq. 3's C_free): read from the URDF through
Pinocchio's collision model, the HFE and KFE drives and the knee (cylinders), the thigh (a box)
and the shank tube (a cylinder), each reduced to points along its axis (at most
:data:`POINT_SPACING` apart) with a radius (the cylinder's radius, or a box's larger half-width
across its long axis). For the terrain the foot sphere and the shank points within reach of it
are dropped (the foot touching the terrain is the contact, not a collision)."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from replicate.kinematics.model import collision_model, leg_kinematics

__all__ = ["FOOT_CLEARANCE", "POINT_SPACING", "LegCollisionPoints", "leg_collision_points"]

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
    geometry: tuple[str, ...] = ()  # (K,) name of the collision object each point samples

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


@functools.lru_cache(maxsize=4)
def leg_collision_points(leg: str, terrain: bool = True) -> LegCollisionPoints:
    """The collision points of ``leg`` (cached). For the terrain (``terrain=True``) the foot
    sphere and the shank near it are left out (the foot touching the ground is the contact, not a
    collision); for self-collision every shape counts, the foot sphere as one point."""
    kin = leg_kinematics(leg)
    centre, sphere_radius = kin.foot_sphere_in_kfe()
    joints, points, radii, names = [], [], [], []
    for obj in collision_model().geometryObjects:
        if obj.parentJoint not in kin.joint_ids:
            continue
        if type(obj.geometry).__name__ == "Sphere":
            if terrain:
                continue
            sampled = (np.array(obj.placement.translation)[None], float(obj.geometry.radius))
        else:
            sampled = _axis_points(obj.placement, obj.geometry)
        if sampled is None:
            continue
        local, radius = sampled
        k = kin.joint_ids.index(obj.parentJoint)
        if terrain and k == 2:  # moves with the foot sphere: drop what its contact would touch
            far = np.linalg.norm(local - centre, axis=1) > sphere_radius + radius + FOOT_CLEARANCE
            local = local[far]
        joints.append(np.full(len(local), k))
        points.append(local)
        radii.append(np.full(len(local), radius))
        names.extend([obj.name] * len(local))
    joint = np.concatenate(joints)
    order = np.argsort(joint, kind="stable")
    return LegCollisionPoints(
        joint=joint[order],
        local=np.concatenate(points)[order],
        radius=np.concatenate(radii)[order],
        geometry=tuple(names[k] for k in order),
    )
