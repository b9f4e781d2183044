"""Leg-terrain collisions and self-collisions: the collision-free set C_free of eq. 3.

A leg's collision shapes are read from the URDF through Pinocchio's collision model: the HFE and
KFE drives and the knee (cylinders), the thigh (a box) and the shank tube (a cylinder), each
reduced to points along its axis (at most 2 cm apart) with a radius (the cylinder's radius, or a
box's larger half-width across its long axis). At a candidate's IK configuration a point collides
when it lies less than its radius above the terrain under it; the terrain under a point is the
highest map cell within its radius (a max filter), so a link next to a wall is caught. Points of
the shank tube within reach of the foot sphere are dropped: the foot touching the terrain is the
contact, not a collision. Map cells outside the map repeat the edge (as the terrain cost does);
NaN cells are treated as no obstacle here (their footholds are infeasible anyway).

Self-collision (the paper's condition): the moving leg at its IK solution intersects the robot's
other collision shapes, the base's primitives (box, drive cylinders, faces, lidar cage, IMU) and
the other three legs at the SRDF's standing pose, for the pairs of links the SRDF leaves enabled
(its ``disable_collisions`` pairs are skipped, as Pinocchio's ``removeCollisionPairs`` does). The
leg is its collision points with their radii (spheres); each obstacle is the exact primitive
(box, cylinder, sphere) placed by Pinocchio's forward kinematics. A foothold under the body is not
infeasible by itself: only where the leg would hit something.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from replicate.kinematics.model import (
    LegKinematics,
    anymal_c_urdf,
    collision_model,
    leg_kinematics,
)
from replicate.maps import edge_pad, position_cells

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


def _nonzero(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero`` of a 2-D mask, the same indices in the same (row-major) order, by a flat
    search: 3-6x faster than NumPy's 2-D ``nonzero`` on the (cells, points) masks here."""
    return np.divmod(np.flatnonzero(mask), mask.shape[1])


def max_filters(heights: np.ndarray, radii: np.ndarray) -> list[np.ndarray]:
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


def leg_terrain_collision(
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
    stack = np.stack(max_filters(heights, filter_cells)).ravel()
    highest = float(stack.max())
    hit = np.zeros(len(q), dtype=bool)
    frames = kin.joint_frames(q) if frames is None else frames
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


@dataclass(frozen=True)
class Obstacles:
    """Collision primitives in the base frame that a leg may hit, and which of its points may."""

    names: tuple[str, ...]  # (M,) collision object names
    kind: np.ndarray  # (M,) BOX, CYLINDER or SPHERE
    rotation: np.ndarray  # (M, 3, 3) primitive axes in the base frame (columns)
    centre: np.ndarray  # (M, 3) [m]
    size: np.ndarray  # (M, 3): box half sides; cylinder (radius, half length, 0); sphere (r, 0, 0)
    bound: np.ndarray  # (M,) radius of a sphere about the centre holding the primitive [m]
    enabled: np.ndarray  # (K, M) whether leg point k and obstacle m form an enabled pair


def _srdf_path():
    return anymal_c_urdf().parent.parent / "srdf" / "anymal.srdf"


@functools.lru_cache(maxsize=4)
def self_collision_obstacles(leg: str) -> Obstacles:
    """The base's shapes and the other legs' shapes at the SRDF standing pose, with the pairs the
    SRDF leaves enabled against ``leg``'s collision points (cached per leg)."""
    import pinocchio as pin

    from replicate.kinematics.model import JOINTS, LEGS, robot_model, standing_pose

    model = robot_model()
    geom = pin.buildGeomFromUrdf(model, str(anymal_c_urdf()), pin.GeometryType.COLLISION)
    geom.addAllCollisionPairs()
    pin.removeCollisionPairs(model, geom, str(_srdf_path()))
    objects = geom.geometryObjects
    pairs = {
        frozenset((objects[p.first].name, objects[p.second].name)) for p in geom.collisionPairs
    }
    q = pin.neutral(model)
    for other in LEGS:
        for name, value in zip(JOINTS, standing_pose(other), strict=True):
            q[model.idx_qs[model.getJointId(f"{other}_{name}")]] = value
    data, gdata = model.createData(), geom.createData()
    pin.updateGeometryPlacements(model, data, geom, gdata, q)
    points = leg_collision_points(leg, terrain=False)
    names, kinds, rotations, centres, sizes, bounds, enabled = [], [], [], [], [], [], []
    for m, obj in enumerate(objects):
        if obj.name.startswith(f"{leg}_"):
            continue  # the moving leg itself
        mask = np.array([frozenset((g, obj.name)) in pairs for g in points.geometry])
        if not mask.any():
            continue
        shape = type(obj.geometry).__name__
        if shape == "Box":
            kind, size = BOX, np.array(obj.geometry.halfSide, dtype=float)
            bound = float(np.linalg.norm(size))
        elif shape == "Cylinder":
            r, h = float(obj.geometry.radius), float(obj.geometry.halfLength)
            kind, size, bound = CYLINDER, np.array([r, h, 0.0]), float(np.hypot(r, h))
        elif shape == "Sphere":
            r = float(obj.geometry.radius)
            kind, size, bound = SPHERE, np.array([r, 0.0, 0.0]), r
        else:
            raise RuntimeError(f"collision object {obj.name} is a {shape}: not supported")
        placement = gdata.oMg[m]
        names.append(obj.name)
        kinds.append(kind)
        rotations.append(np.array(placement.rotation))
        centres.append(np.array(placement.translation))
        sizes.append(size)
        bounds.append(bound)
        enabled.append(mask)
    return Obstacles(
        names=tuple(names),
        kind=np.array(kinds, dtype=int),
        rotation=np.array(rotations).reshape(-1, 3, 3),
        centre=np.array(centres).reshape(-1, 3),
        size=np.array(sizes).reshape(-1, 3),
        bound=np.array(bounds),
        enabled=np.array(enabled).T.reshape(len(points.joint), -1),
    )


def primitive_distance(local: np.ndarray, kind: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Distance [m] of points to primitives, each point ``(P, 3)`` in its primitive's own frame
    (``kind (P,)``, ``size (P, 3)`` as in :class:`Obstacles`; a cylinder's axis is its local z);
    0 inside."""
    box = np.linalg.norm(np.maximum(np.abs(local) - size, 0.0), axis=1)
    radial = np.maximum(np.hypot(local[:, 0], local[:, 1]) - size[:, 0], 0.0)
    cylinder = np.hypot(radial, np.maximum(np.abs(local[:, 2]) - size[:, 1], 0.0))
    sphere = np.maximum(np.linalg.norm(local, axis=1) - size[:, 0], 0.0)
    return np.where(kind == BOX, box, np.where(kind == CYLINDER, cylinder, sphere))


@functools.lru_cache(maxsize=4)
def _point_groups(leg: str) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """The leg's collision points grouped by collision object: ``(joint, point indices, local
    centre of the group's bounding sphere, its radius incl. the points' radii)``."""
    points = leg_collision_points(leg, terrain=False)
    groups = []
    for name in dict.fromkeys(points.geometry):
        index = np.array([k for k, g in enumerate(points.geometry) if g == name])
        local = points.local[index]
        centre = 0.5 * (local.min(axis=0) + local.max(axis=0))
        extent = float(np.max(np.linalg.norm(local - centre, axis=1) + points.radius[index]))
        groups.append((int(points.joint[index[0]]), index, centre, extent))
    return groups


def self_collision(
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
    frames = kin.joint_frames(q) if frames is None else frames
    for joint, groups, centres, reach2 in _broad_phase(kin.leg):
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


#: Added to the bounding spheres' reach in the broad phase [m]: only more exact checks.
_BROAD_SLACK = 1e-6


@functools.lru_cache(maxsize=4)
def _broad_phase(leg: str) -> list[tuple[int, list[np.ndarray], np.ndarray, np.ndarray]]:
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
