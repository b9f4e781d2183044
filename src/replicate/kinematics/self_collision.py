"""Self-collision (eq. 3's C_free, the paper's condition): the moving leg at its IK solution
intersects the robot's other collision shapes, the base's primitives (box, drive cylinders, faces,
lidar cage, IMU) and the other three legs at the SRDF's standing pose, for the pairs of links the
SRDF leaves enabled (its ``disable_collisions`` pairs are skipped, as Pinocchio's
``removeCollisionPairs`` does). The leg is its collision points with their radii (spheres); each
obstacle is the exact primitive (box, cylinder, sphere) placed by Pinocchio's forward
kinematics. A foothold under the body is not infeasible by itself: only where the leg would hit
something."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from replicate.kinematics.collision_points import leg_collision_points
from replicate.kinematics.model import (
    JOINTS,
    LEGS,
    LegKinematics,
    anymal_c_urdf,
    leg_kinematics,
    robot_model,
    standing_pose,
)

__all__ = [
    "TABLE_STEP",
    "Obstacles",
    "primitive_distance",
    "self_collision",
    "self_collision_obstacles",
]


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

    Three exact prunings: a joint-space table first (:func:`_self_collision_table`: most
    configurations lie in a cell that holds no collision), then bounding spheres, each collision
    object's points against each obstacle's sphere (one product per joint), then the exact
    primitive distance of the points of every pair that passes, all pairs in one pass.
    ``frames``: ``kin.joint_frames(q)`` when the caller has them already (the kinematic cost
    shares them with the terrain check).
    """
    hit = np.zeros(len(q), dtype=bool)
    if not len(q) or not len(_broad_phase(kin.leg).joint):
        return hit
    rows = _self_collision_table(kin.leg).possible(q)
    if not len(rows):
        return hit
    if frames is None:
        frames = kin.joint_frames(q[rows])
    elif len(rows) < len(q):
        frames = [(rotation[rows], translation[rows]) for rotation, translation in frames]
    hit[rows] = _touching(kin.leg, frames)
    return hit


def _gather_frames(
    frames: list[tuple[np.ndarray, np.ndarray]], joint: np.ndarray, rows: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The placements ``(R (P, 3, 3), t (P, 3))`` of ``joint[p]`` at configuration ``rows[p]``."""
    rotation, translation = np.empty((len(rows), 3, 3)), np.empty((len(rows), 3))
    for k, (r, t) in enumerate(frames):
        mine = joint == k
        if mine.any():
            rotation[mine], translation[mine] = r[rows[mine]], t[rows[mine]]
    return rotation, translation


def _touching(leg: str, frames: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """The exact check of :func:`self_collision` without its table, ``(N,)``, on the joint
    placements of N configurations: bounding spheres, then the primitive distance of the points
    of every pair that passes, all pairs in one pass."""
    points = leg_collision_points(leg, terrain=False)
    obstacles = self_collision_obstacles(leg)
    broad = _broad_phase(leg)
    hit = np.zeros(len(frames[0][0]), dtype=bool)
    close = _close_pairs(broad, frames, obstacles.centre, broad.reach2)
    if not len(close):
        return hit
    n, g, m = close
    # Every point of each close (configuration, group, obstacle), padded to the largest group
    # (the padding is masked out).
    index = broad.index[g]  # (P, k)
    rotation, translation = _gather_frames(frames, broad.joint[g], n)
    world = points.local[index] @ rotation.transpose(0, 2, 1) + translation[:, None]  # (P, k, 3)
    frame = (world - obstacles.centre[m, None]) @ obstacles.rotation[m]
    k = index.shape[1]
    kinds, sizes = np.repeat(obstacles.kind[m], k), np.repeat(obstacles.size[m], k, axis=0)
    d = primitive_distance(frame.reshape(-1, 3), kinds, sizes).reshape(-1, k)
    touching = (d < points.radius[index]) & obstacles.enabled[index, m[:, None]] & broad.valid[g]
    hit[n[touching.any(axis=1)]] = True
    return hit


def _close_pairs(
    broad: _BroadPhase,
    frames: list[tuple[np.ndarray, np.ndarray]],
    centres: np.ndarray,
    reach2: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | tuple[()]:
    """The (configuration, group, obstacle) index triples whose bounding spheres' centres lie
    closer than the reach, for configurations with ``frames`` and obstacles at ``centres (M, 3)``;
    ``reach2 (G, M)``: squared reach less ``|o|^2``. Empty when none is."""
    # (N, G, 3) group centres in the base frame, then (N, G, M) squared distances to the
    # obstacles' centres, as |c|^2 - 2 c.o + |o|^2 (BLAS products); the reach carries a slack
    # far above that form's rounding, so a pair is never pruned by it, only checked exactly.
    n = len(frames[0][0])
    middle = np.concatenate(
        [
            (frames[k][0].reshape(3 * n, 3) @ local.T).reshape(n, 3, -1).transpose(0, 2, 1)
            + frames[k][1][:, None]
            for k, local in broad.centres
        ],
        axis=1,
    )
    d2 = np.einsum("nga,nga->ng", middle, middle)[:, :, None] - 2.0 * (middle @ centres.T)
    close = np.flatnonzero(d2 < reach2)
    if not len(close):
        return ()
    rows, rest = np.divmod(close, d2.shape[1] * d2.shape[2])
    return (rows, *np.divmod(rest, d2.shape[2]))


#: Added to the bounding spheres' reach in the broad phase [m]: only more exact checks.
_BROAD_SLACK = 1e-6


@dataclass(frozen=True)
class _BroadPhase:
    """The leg's collision objects that have an enabled pair (``G`` groups, by joint), for
    :func:`self_collision`."""

    centres: tuple[tuple[int, np.ndarray], ...]  # (joint, (G_j, 3) bounding-sphere centres)
    reach: np.ndarray  # (G, M) centre distance below which a pair may touch [m]; -inf: disabled
    reach2: np.ndarray  # (G, M) reach^2 less |o|^2 (what the broad phase compares)
    joint: np.ndarray  # (G,) the joint each group moves with
    index: np.ndarray  # (G, k) its point indices, padded with its first to the largest group
    valid: np.ndarray  # (G, k) False on the padding


@functools.lru_cache(maxsize=4)
def _broad_phase(leg: str) -> _BroadPhase:
    """The bounding spheres of the leg's collision objects and the squared reach to each
    obstacle (``-inf`` where no pair is enabled, so that the sphere test fails), cached per leg."""
    obstacles = self_collision_obstacles(leg)
    rows = []
    for joint, index, centre, extent in _point_groups(leg):
        enabled = obstacles.enabled[index].any(axis=0)  # (M,)
        if enabled.any():
            reach = np.where(enabled, obstacles.bound + extent + _BROAD_SLACK, -np.inf)
            rows.append((joint, index, centre, reach))
    rows.sort(key=lambda row: row[0])  # stable: the groups' own order within a joint
    width = max((len(index) for _, index, _, _ in rows), default=1)
    joints = np.array([joint for joint, _, _, _ in rows], dtype=np.intp)
    reach = np.array([reach for _, _, _, reach in rows]).reshape(len(rows), len(obstacles.bound))
    # less |o|^2, which the broad phase leaves out of its squared distances
    reach2 = np.where(reach > 0, reach**2 - np.sum(obstacles.centre**2, axis=1), -np.inf)
    broad = _BroadPhase(
        centres=tuple(
            (int(k), np.array([centre for joint, _, centre, _ in rows if joint == k]))
            for k in np.unique(joints)
        ),
        reach=reach,
        reach2=reach2,
        joint=joints,
        index=np.array([np.resize(index, width) for _, index, _, _ in rows], dtype=np.intp).reshape(
            len(rows), width
        ),
        valid=np.array([np.arange(width) < len(index) for _, index, _, _ in rows]).reshape(
            len(rows), width
        ),
    )
    for array in (broad.reach, broad.reach2, broad.joint, broad.index, broad.valid):
        array.setflags(write=False)
    return broad


#: Added to the exact pass's reach when the table is built [m]: far above its rounding.
_TABLE_SLACK = 1e-9

#: Joint-space cell size of the self-collision table [rad] (:func:`_self_collision_table`).
TABLE_STEP = 0.05
#: How far outside the joint limits a configuration still uses the table [cells] (the IK accepts
#: 1e-12 rad beyond them); the table's bound covers it, and the rounding of the cell lookup.
_TABLE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class _SelfCollisionTable:
    """Joint-space cells ``TABLE_STEP`` wide over a leg's limits, each marked when one of its
    configurations may collide with the body or the other legs."""

    lower: np.ndarray  # (3,) the limits' lower corner, the corner of cell (0, 0, 0) [rad]
    counts: np.ndarray  # (3,) cells per joint
    strides: np.ndarray  # (3,) of the row-major cells
    maybe: np.ndarray  # (prod(counts),) bool, row-major cells

    def possible(self, q: np.ndarray) -> np.ndarray:
        """Indices of the configurations ``(N, 3)`` that may collide: those in a marked cell or
        outside the limits (NaN included), to be checked exactly."""
        u = (q - self.lower) * (1.0 / TABLE_STEP)  # fractional cells
        inside = np.all((u >= -_TABLE_TOLERANCE) & (u <= self.counts + _TABLE_TOLERANCE), axis=1)
        with np.errstate(invalid="ignore"):  # NaN rows: outside, whatever their cell
            cell = np.minimum(u, self.counts - 1).astype(np.intp)  # truncation: (-tol, 0) -> 0
        flat = np.where(inside, cell @ self.strides, 0)
        return np.flatnonzero(~inside | self.maybe[flat])


def _cell_motion(half: float, links: list[float], joint: int, point: np.ndarray) -> float:
    """How far a point at ``point`` in ``joint``'s frame can move when every joint turns by at
    most ``half`` [rad] [m]: the sum over the joints up to its own of ``half`` times the
    distance to that joint's axis, bounded by the link lengths ``links`` (parent joint -> joint
    k) from that joint to ``joint`` plus the point's distance from ``joint``'s origin."""
    return half * sum(
        sum(links[j + 1 : joint + 1]) + float(np.linalg.norm(point)) for j in range(joint + 1)
    )


def _refine_marked_cells(
    leg: str, centres: np.ndarray, maybe: np.ndarray, half: float, links: list[float]
) -> None:
    """Unmark (in place) the table cells whose centre keeps every enabled pair of a collision
    point and an obstacle farther apart than the point's radius plus how far the point can move
    within the cell (``half`` [rad] of every joint, the lever arms of ``links``): the distance
    to a convex primitive changes by no more than the point moves, so no configuration of such
    a cell touches (:func:`_touching`'s exact test, ``d < radius``)."""
    kin = leg_kinematics(leg)
    points = leg_collision_points(leg, terrain=False)
    obstacles = self_collision_obstacles(leg)
    moves = zip(points.joint, points.local, strict=True)
    grow = np.array([_cell_motion(half, links, int(k), c) for k, c in moves])
    pk, pm = np.nonzero(obstacles.enabled)  # the enabled (point, obstacle) pairs
    reach = points.radius[pk] + grow[pk] + _TABLE_SLACK
    kinds, sizes = obstacles.kind[pm], obstacles.size[pm]
    marked = np.flatnonzero(maybe)
    for start in range(0, len(marked), 1024):
        cells = marked[start : start + 1024]
        frames = kin.joint_frames(centres[cells])
        world = np.concatenate(
            [
                points.local[lo:hi] @ rotation.transpose(0, 2, 1) + translation[:, None]
                for (rotation, translation), (lo, hi) in zip(frames, points.slices, strict=True)
            ],
            axis=1,
        )  # (C, K, 3), the points in their sorted order
        offset = world[:, pk] - obstacles.centre[pm]  # (C, E, 3) from each pair's obstacle
        local = np.einsum("cpa,pab->cpb", offset, obstacles.rotation[pm])
        d = primitive_distance(
            local.reshape(-1, 3), np.tile(kinds, len(cells)), np.tile(sizes, (len(cells), 1))
        ).reshape(len(cells), len(pk))
        maybe[cells[~np.any(d < reach, axis=1)]] = False


@functools.lru_cache(maxsize=4)
def _self_collision_table(leg: str) -> _SelfCollisionTable:
    """The self-collision table of a leg (cached; about 0.4 s to build on the Xeon).

    A cell is marked when the broad phase of :func:`self_collision` at its centre passes a pair
    with each group's reach grown by how far its bounding sphere's centre can move within the
    cell: a rotation by ``d`` about an axis at distance ``r`` moves a point by at most ``r |d|``,
    the distance to joint j's axis is at most the chain's link lengths from joint j to the
    group's joint plus the centre's distance from that joint, and ``|d|`` is at most half a cell
    (plus the tolerance). So an unmarked cell holds no configuration the exact check would find
    colliding: the table only saves work. The marked cells then go through the same bound on
    every collision point (:func:`_refine_marked_cells`), which unmarks most of them.
    """
    kin = leg_kinematics(leg)
    broad = _broad_phase(leg)
    obstacles = self_collision_obstacles(leg)
    lower = kin.lower_limits
    counts = np.ceil((kin.upper_limits - lower) / TABLE_STEP).astype(np.intp)
    half = (0.5 + _TABLE_TOLERANCE) * TABLE_STEP  # [rad] from a cell's centre to its edge
    # Joint j's axis passes through its origin: the distance from it to a group centre of joint
    # k is at most the link lengths from joint j to k plus the centre's distance from joint k.
    links = [float(np.linalg.norm(t)) for t in kin.joint_offsets]  # parent joint -> joint k
    grow = np.array([_cell_motion(half, links, k, c) for k, local in broad.centres for c in local])
    grown = broad.reach + grow[:, None]
    reach2 = np.where(grown > 0, grown**2 - np.sum(obstacles.centre**2, axis=1), -np.inf)
    axes = [lower[j] + (np.arange(counts[j]) + 0.5) * TABLE_STEP for j in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    maybe = np.zeros(len(centres), dtype=bool)
    for start in range(0, len(centres), 8192):
        chunk = slice(start, start + 8192)
        close = _close_pairs(broad, kin.joint_frames(centres[chunk]), obstacles.centre, reach2)
        if len(close):
            maybe[start + close[0]] = True
    _refine_marked_cells(leg, centres, maybe, half, links)
    strides = np.array([counts[1] * counts[2], counts[2], 1], dtype=np.intp)
    table = _SelfCollisionTable(lower=lower, counts=counts, strides=strides, maybe=maybe)
    for array in (table.counts, table.strides, table.maybe):
        array.setflags(write=False)
    return table
