"""ANYmal C leg kinematics: the model, joint limits, forward and closed-form inverse kinematics
(paper Sec. III-B; the configuration behind eqs. 3-4).

The robot is ``anymal_c_simple_description`` from the PyPI package ``example-robot-data``, read
once per process with Pinocchio (fixed base). Every number used here is read from that model:
joint placements (for the vectorised chain), the foot sphere, the collision geometry.

Frames: positions are in the base frame (x forward, y left, z up). A leg's *hip* is its HAA joint
origin (the ``<LEG>_HIP`` frame), ``(+-0.2999, +-0.104, 0)``; hip-centred maps are centred on it
(docs/conventions.md). Each joint of a leg turns about its own x axis; at zero HAA, HFE and KFE axes
are the base's +-y, so a leg is an HAA roll followed by a planar two-link chain, which
:meth:`LegKinematics.inverse` solves in closed form.

Joint limits. HAA limits are the URDF's. The URDF's HFE/KFE limits (+-3 pi) are placeholders, so
we set (front legs; hind legs mirrored, i.e. negated and swapped):

- HFE in [-1.2, 1.4] rad: the thigh swings at most 69 deg forward and 80 deg backward of
  vertical, a walking range that keeps the knee below the hip;
- KFE in [-2.4, 0.0] rad: knee inward (front KFE negative, hind positive, as ANYmal C walks and
  as the SRDF's ``standing`` pose HAA -+0.1, HFE +-0.7, KFE -+1.0 has it), never inverted: the
  straight leg is at KFE = +0.2545 (the shank's 14.6 deg forward offset), so 0.0 keeps 14.6 deg
  from the singularity; -2.4 folds the shank to 28 deg from the thigh, short of their collision.

These are our choice (ANYbotics publishes no software limits for ANYmal C); they contain the
SRDF's standing pose and legged_gym's default pose (HFE +-0.4, KFE -+0.8).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np

from replicate.maps import MIRROR  # the mirror is map geometry; re-exported here

__all__ = [
    "FRONT_HFE_LIMITS",
    "FRONT_KFE_LIMITS",
    "JOINTS",
    "JOINT_MIRROR",
    "LEGS",
    "URDF_SUFFIX",
    "LegKinematics",
    "anymal_c_srdf",
    "anymal_c_urdf",
    "check_leg",
    "check_points",
    "collision_model",
    "inverse_legs",
    "leg_kinematics",
    "robot_model",
    "standing_pose",
]

LEGS = ("LF", "RF", "LH", "RH")
JOINTS = ("HAA", "HFE", "KFE")
URDF_SUFFIX = "anymal_c_simple_description/urdf/anymal.urdf"

#: Chosen HFE/KFE limits of the front legs [rad] (module docstring); hind legs are mirrored.
FRONT_HFE_LIMITS = (-1.2, 1.4)
FRONT_KFE_LIMITS = (-2.4, 0.0)


@functools.lru_cache(maxsize=1)
def anymal_c_urdf() -> Path:
    """Path of ANYmal C's URDF inside the installed ``example-robot-data`` package (looked up
    once per process: the lookup reads the package's whole file list)."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise FileNotFoundError(
            "the PyPI package example-robot-data is not installed (pip install example-robot-data)"
        ) from None
    for file in dist.files or ():
        if str(file).replace("\\", "/").endswith(URDF_SUFFIX):
            path = Path(dist.locate_file(file))
            if path.is_file():
                return path
    raise FileNotFoundError(f"example-robot-data {dist.version} has no {URDF_SUFFIX}")


def anymal_c_srdf() -> Path:
    """Path of ANYmal C's SRDF (next to the URDF in ``example-robot-data``)."""
    path = anymal_c_urdf().parents[1] / "srdf" / "anymal.srdf"
    if not path.is_file():
        raise FileNotFoundError(f"no SRDF at {path}")
    return path


@functools.lru_cache(maxsize=1)
def _srdf_standing() -> dict[str, float]:
    import xml.etree.ElementTree as ET

    root = ET.parse(anymal_c_srdf()).getroot()
    for state in root.iter("group_state"):
        if state.get("name") == "standing":
            return {
                j.get("name"): float(j.get("value"))
                for j in state.iter("joint")
                if j.get("name") != "root_joint"
            }
    raise ValueError(f"{anymal_c_srdf()} has no 'standing' group state")


def standing_pose(leg: str) -> np.ndarray:
    """The SRDF's ``standing`` joint angles ``(HAA, HFE, KFE)`` of a leg [rad]."""
    pose = _srdf_standing()
    return np.array([pose[f"{check_leg(leg)}_{j}"] for j in JOINTS])


@functools.lru_cache(maxsize=1)
def robot_model():
    """The Pinocchio model of ANYmal C (fixed base), built once per process."""
    import pinocchio as pin

    return pin.buildModelFromUrdf(str(anymal_c_urdf()))


@functools.lru_cache(maxsize=1)
def collision_model():
    """The Pinocchio collision geometry of ANYmal C, built once per process."""
    import pinocchio as pin

    return pin.buildGeomFromUrdf(robot_model(), str(anymal_c_urdf()), pin.GeometryType.COLLISION)


def check_leg(leg: str) -> str:
    if leg not in LEGS:
        raise ValueError(f"unknown leg {leg!r}; legs are {LEGS}")
    return leg


def _skew(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cross-product matrix ``K`` of a unit axis and ``K^2`` (Rodrigues' formula)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return k, k @ k


def _joint_axis(model, joint_id: int) -> np.ndarray:
    """Unit axis of a revolute joint in its own frame, measured by Pinocchio's own FK."""
    import pinocchio as pin

    data = model.createData()
    q = np.zeros(model.nq)
    q[model.idx_qs[joint_id]] = 1.0
    pin.forwardKinematics(model, data, q)
    parent = model.parents[joint_id]
    motion = (data.oMi[parent] * model.jointPlacements[joint_id]).inverse() * data.oMi[joint_id]
    axis = np.array(pin.log3(motion.rotation))
    if abs(np.linalg.norm(axis) - 1.0) > 1e-9 or np.linalg.norm(motion.translation) > 1e-12:
        raise RuntimeError(f"joint {model.names[joint_id]} is not a revolute joint")
    return axis


#: How far beyond a joint limit the inverse kinematics still accepts an angle [rad] (rounding).
_LIMIT_TOLERANCE = 1e-12


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi): ``(angle + pi) % 2 pi - pi``, the remainder (slow in NumPy)
    only where ``angle + pi`` lies outside [0, 2 pi) (where it is that value itself)."""
    shifted = angle + np.pi
    inside = (shifted >= 0.0) & (shifted < 2 * np.pi)
    if not inside.all():
        shifted = np.where(inside, shifted, shifted % (2 * np.pi))
    return shifted - np.pi


def check_points(p: np.ndarray, name: str = "p") -> np.ndarray:
    """``(N, 3)`` float64 positions, finite, or ``ValueError`` naming the problem."""
    p = np.asarray(p, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {p.shape}")
    if not np.isfinite(p).all():
        rows = np.flatnonzero(~np.isfinite(p).all(axis=1))
        raise ValueError(f"{name} holds NaN or inf values, rows {rows[:5].tolist()}")
    return p


@dataclass(frozen=True)
class _Chain:
    """A leg's joint placements (parent joint -> joint) and its FOOT frame, read from the model."""

    rotations: tuple[np.ndarray, np.ndarray, np.ndarray]  # (3, 3) each
    translations: tuple[np.ndarray, np.ndarray, np.ndarray]  # (3,) each
    axes: tuple[np.ndarray, np.ndarray, np.ndarray]  # joint axes in their own frames (3,) each
    foot: np.ndarray  # FOOT frame origin in the KFE joint frame (3,)
    foot_rotation: np.ndarray  # FOOT frame orientation in the KFE joint frame (3, 3)


class LegKinematics:
    """Forward and inverse kinematics of one ANYmal C leg, vectorised over N configurations.

    Parameters
    ----------
    leg : {"LF", "RF", "LH", "RH"}
    """

    def __init__(self, leg: str = "LF") -> None:
        self.leg = check_leg(leg)
        self.front = leg[1] == "F"
        model = robot_model()
        ids = [model.getJointId(f"{leg}_{j}") for j in JOINTS]
        self.joint_ids = tuple(ids)
        self.q_index = tuple(model.idx_qs[j] for j in ids)
        foot_frame = model.frames[model.getFrameId(f"{leg}_FOOT")]
        if foot_frame.parentJoint != ids[2]:
            raise RuntimeError(f"{leg}_FOOT is not attached to {leg}_KFE in the model")
        self._chain = _Chain(
            rotations=tuple(np.array(model.jointPlacements[j].rotation) for j in ids),
            translations=tuple(np.array(model.jointPlacements[j].translation) for j in ids),
            axes=tuple(_joint_axis(model, j) for j in ids),
            foot=np.array(foot_frame.placement.translation),
            foot_rotation=np.array(foot_frame.placement.rotation),
        )
        haa_lower, haa_upper = (
            model.lowerPositionLimit[ids[0] - 1],
            model.upperPositionLimit[ids[0] - 1],
        )
        sign = 1.0 if self.front else -1.0
        hfe = sorted(sign * v + 0.0 for v in FRONT_HFE_LIMITS)  # + 0.0: no negative zero
        kfe = sorted(sign * v + 0.0 for v in FRONT_KFE_LIMITS)
        self.lower_limits = np.array([haa_lower, hfe[0], kfe[0]])
        self.upper_limits = np.array([haa_upper, hfe[1], kfe[1]])
        for array in (self.lower_limits, self.upper_limits):
            array.setflags(write=False)
        self._skew = tuple(_skew(axis) for axis in self._chain.axes)
        self._identity = tuple(np.array_equal(r, np.eye(3)) for r in self._chain.rotations)
        self._planar_geometry()
        self._foot_sphere = self._read_foot_sphere()

    # ----------------------------------------------------------------------------- forward
    @property
    def hip(self) -> np.ndarray:
        """The hip (HAA joint origin) in the base frame, ``(3,)``."""
        return self._chain.translations[0].copy()

    @property
    def joint_offsets(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each joint's origin in its parent joint's frame (HAA's in the base frame), ``(3,)``
        each [m]: the fixed placements of the chain, whatever the joint angles."""
        return tuple(t.copy() for t in self._chain.translations)

    @property
    def axis_signs(self) -> np.ndarray:
        """``(3,)`` +-1: whether HAA, HFE, KFE turn about +x, +y, +y or the opposite axis."""
        return self._signs.copy()

    @property
    def link_offsets(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The leg's link vectors at zero joint angles in the base frame, each ``(3,)`` [m]:
        HAA -> HFE, HFE -> KFE and KFE -> FOOT (what the closed-form IK is built from)."""
        return self._a.copy(), self._b.copy(), self._c.copy()

    @functools.cached_property
    def max_reach(self) -> float:
        """An upper bound on the FOOT frame's distance from the hip over the joint limits [m].

        The hip lies on the HAA axis, so the distance depends on HFE and KFE only: the maximum
        over a 0.005 rad grid of both, plus the grid's worst error (leg length x half a step).
        """
        step = 0.005
        q2 = np.arange(self.lower_limits[1], self.upper_limits[1] + step, step)
        q3 = np.arange(self.lower_limits[2], self.upper_limits[2] + step, step)
        lo, hi = self.lower_limits, self.upper_limits
        g2, g3 = np.meshgrid(np.clip(q2, lo[1], hi[1]), np.clip(q3, lo[2], hi[2]))
        q = np.stack([np.zeros(g2.size), g2.ravel(), g3.ravel()], axis=1)
        distance = np.linalg.norm(self.forward(q) - self.hip, axis=1)
        return float(distance.max() + distance.max() * step)

    def joint_frames(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """World (base) placements ``(R (N, 3, 3), t (N, 3))`` of the HAA, HFE and KFE joints."""
        q = np.asarray(q, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 3:
            raise ValueError(f"q must have shape (N, 3), got {q.shape}")
        n = len(q)
        frames = []
        # HAA: its parent is the base, so A = P and its products with K, K^2 are constants.
        fixed, (k1, k2) = self._chain.rotations[0], self._skew[0]
        s, c = np.sin(q[:, 0])[:, None, None], np.cos(q[:, 0])[:, None, None]
        rotation = fixed + s * (fixed @ k1) + (1.0 - c) * (fixed @ k2)
        translation = np.broadcast_to(self._chain.translations[0], (n, 3))
        frames.append((rotation, translation))
        for k in (1, 2):
            translation = translation + (
                rotation.reshape(3 * n, 3) @ self._chain.translations[k]
            ).reshape(n, 3)
            # R_parent P Rot(axis, q) = A + sin q (A K) + (1 - cos q) (A K^2), A = R_parent P
            # (Rodrigues): (3N, 3) @ (3, 3) products instead of N small ones.
            placement = self._chain.rotations[k]
            fixed = (
                rotation  # an identity placement (KFE's) multiplies exactly
                if self._identity[k]
                else (rotation.reshape(3 * n, 3) @ placement).reshape(n, 3, 3)
            )
            k1, k2 = self._skew[k]
            s, c = np.sin(q[:, k])[:, None, None], np.cos(q[:, k])[:, None, None]
            flat = fixed.reshape(3 * n, 3)
            rotation = (
                fixed + s * (flat @ k1).reshape(n, 3, 3) + (1.0 - c) * (flat @ k2).reshape(n, 3, 3)
            )
            frames.append((rotation, translation))
        return frames

    def forward(self, q: np.ndarray) -> np.ndarray:
        """FOOT frame positions in the base frame, ``(N, 3)`` [m], of configurations ``(N, 3)``."""
        rotation, translation = self.joint_frames(q)[2]
        return translation + rotation @ self._chain.foot

    def foot_orientation(self, q: np.ndarray) -> np.ndarray:
        """FOOT frame orientations in the base frame ``(N, 3, 3)`` of configurations ``(N, 3)``."""
        rotation = self.joint_frames(q)[2][0]
        return rotation @ self._chain.foot_rotation

    # ----------------------------------------------------------------------------- inverse
    def _planar_geometry(self) -> None:
        """The HAA roll + planar two-link decomposition at q = 0, and its axis signs."""
        frames = self.joint_frames(np.zeros((1, 3)))
        (r1, t1), (r2, t2), (r3, t3) = ((r[0], t[0]) for r, t in frames)
        foot = t3 + r3 @ self._chain.foot
        axes = [r @ a for r, a in zip((r1, r2, r3), self._chain.axes, strict=True)]
        expected = [np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 1.0, 0])]
        signs = []
        for axis, ref, name in zip(axes, expected, JOINTS, strict=True):
            s = float(axis @ ref)
            if abs(abs(s) - 1.0) > 1e-9:
                raise RuntimeError(f"{self.leg}_{name} axis {axis} is not along {ref}")
            signs.append(np.sign(s))
        self._signs = np.array(signs)
        self._a = t2 - t1  # HAA -> HFE
        self._b = t3 - t2  # HFE -> KFE at q = 0
        self._c = foot - t3  # KFE -> FOOT at q = 0
        self._lateral = self._a[1] + self._b[1] + self._c[1]
        b, c = self._b[[0, 2]], self._c[[0, 2]]
        self._bc = (b @ b, c @ c)
        dot, cross = b @ c, b[0] * c[1] - b[1] * c[0]
        self._knee_r = float(np.hypot(dot, cross))
        self._knee_delta = float(np.arctan2(cross, dot))

    def inverse(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closed-form inverse kinematics of the FOOT frame, knee inward, vectorised.

        Parameters
        ----------
        p : ndarray, shape (N, 3)
            FOOT frame positions in the base frame [m].

        Returns
        -------
        q : ndarray, shape (N, 3)
            ``(HAA, HFE, KFE)`` [rad]; NaN where unreachable.
        ok : ndarray, shape (N,), bool
            Reachable and within the joint limits.
        """
        p = check_points(p)
        w = p - self.hip
        r2 = w[:, 1] ** 2 + w[:, 2] ** 2
        depth = np.sqrt(np.maximum(r2 - self._lateral**2, 0.0))
        # Foot below the hip in the HAA-rotated frame first; the branch above only where the
        # first is outside the limits (a knee folded far forward can lift the foot above the hip).
        q, ok = self._solve(w, -depth)
        retry = np.flatnonzero(~ok)
        if len(retry):
            # Only where that branch's HAA angle lies within its limits (rarely anywhere).
            q1 = self._signs[0] * _wrap(
                np.arctan2(w[retry, 2], w[retry, 1]) - np.arctan2(depth[retry], self._lateral)
            )
            tol = _LIMIT_TOLERANCE
            retry = retry[(q1 >= self.lower_limits[0] - tol) & (q1 <= self.upper_limits[0] + tol)]
        if len(retry):
            q_up, ok_up = self._solve(w[retry], depth[retry])
            q[retry[ok_up]], ok[retry[ok_up]] = q_up[ok_up], True
        ok &= r2 >= self._lateral**2
        return q, ok

    def _solve(self, w: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One HAA branch: the foot at height ``z`` below (or above) the hip in the HAA frame."""
        s1, s2, s3 = self._signs
        d = self._lateral
        # HAA: (w_y, w_z) = Rx(s1 q1) (d, z).
        q1 = s1 * _wrap(np.arctan2(w[:, 2], w[:, 1]) - np.arctan2(z, d))
        # Planar chain in the HAA-rotated frame: (x, z) - a = Ry(s2 q2) (b + Ry(s3 q3) c).
        px, pz = w[:, 0] - self._a[0], z - self._a[2]
        bb, cc = self._bc
        k = (px**2 + pz**2 - bb - cc) / (2.0 * self._knee_r)
        reach = np.abs(k) <= 1.0
        bend = np.arccos(np.minimum(np.maximum(k, -1.0), 1.0))  # np.clip, without its overhead
        # Knee inward: front legs bend to the negative side of the straight leg, hind legs positive.
        phi = self._knee_delta + (-bend if (self.front == (s3 > 0)) else bend)
        cphi, sphi = np.cos(phi), np.sin(phi)
        cx, cz = self._c[0], self._c[2]
        vx = self._b[0] + cx * cphi + cz * sphi
        vz = self._b[2] - cx * sphi + cz * cphi
        q2 = s2 * _wrap(np.arctan2(px, pz) - np.arctan2(vx, vz))
        q = np.stack([q1, q2, _wrap(s3 * phi)], axis=1)
        tol = _LIMIT_TOLERANCE
        within = np.all((q >= self.lower_limits - tol) & (q <= self.upper_limits + tol), axis=1)
        q[~reach] = np.nan
        return q, reach & within

    # ----------------------------------------------------------------------------- the foot
    def foot_sphere_in_kfe(self) -> tuple[np.ndarray, float]:
        """The foot sphere's centre in the KFE joint frame ``(3,)`` and its radius [m] (URDF)."""
        return self._foot_sphere

    @property
    def contact_offset(self) -> float:
        """Height of the FOOT frame above the sphere's contact point with a vertical shank [m].

        The sphere (r = 0.03) is centred 0.0225 m above the FOOT frame, so this is 0.0075 m.
        """
        centre, radius = self._foot_sphere
        above_foot = self._chain.foot_rotation.T @ (centre - self._chain.foot)
        return radius - float(above_foot[2])

    def _read_foot_sphere(self) -> tuple[np.ndarray, float]:
        spheres = [
            obj
            for obj in collision_model().geometryObjects
            if obj.parentJoint == self.joint_ids[2] and type(obj.geometry).__name__ == "Sphere"
        ]
        if len(spheres) != 1:
            raise RuntimeError(f"{self.leg}: expected one foot sphere, found {len(spheres)}")
        centre = np.array(spheres[0].placement.translation)
        centre.setflags(write=False)
        return centre, float(spheres[0].geometry.radius)

    # ----------------------------------------------------------------------------- mirroring
    def to_reference(self, p_hip: np.ndarray) -> np.ndarray:
        """Mirror hip-frame positions of this leg onto LF's hip frame (docs/conventions.md)."""
        mx, my = MIRROR[self.leg]
        return p_hip * np.array([mx, my, 1.0])

    def __repr__(self) -> str:
        return f"LegKinematics({self.leg!r})"


@functools.lru_cache(maxsize=4)
def leg_kinematics(leg: str) -> LegKinematics:
    """The (cached) :class:`LegKinematics` of a leg."""
    return LegKinematics(check_leg(leg))


#: Sign flips of (HAA, HFE, KFE) that map a leg's joint angles onto LF's at mirrored positions:
#: q_leg(p) = JOINT_MIRROR[leg] * q_LF(mirror(p)) (ANYmal C is mirror-symmetric; tested).
JOINT_MIRROR = {leg: (my, mx, mx) for leg, (mx, my) in MIRROR.items()}


@functools.lru_cache(maxsize=1)
def _leg_mirrors() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per leg (``LEGS`` order, shape ``(4, 1, 3)`` each): hip, position mirror, joint signs."""
    hips = np.stack([leg_kinematics(leg).hip for leg in LEGS])[:, None]
    mirror = np.array([[*MIRROR[leg], 1.0] for leg in LEGS])[:, None]
    signs = np.array([JOINT_MIRROR[leg] for leg in LEGS], dtype=np.float64)[:, None]
    for array in (hips, mirror, signs):
        array.setflags(write=False)
    return hips, mirror, signs


def inverse_legs(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse kinematics of all four legs in one vectorised call (LF's solver on mirrored
    positions), equal to each leg's :meth:`LegKinematics.inverse`.

    Parameters
    ----------
    p : ndarray, shape (4, 3) or (4, N, 3)
        FOOT frame positions in the base frame [m], legs in ``LEGS`` order.

    Returns
    -------
    q : ndarray, shape (4, 3) or (4, N, 3)
        ``(HAA, HFE, KFE)`` [rad]; NaN where unreachable.
    ok : ndarray, shape (4,) or (4, N), bool
        Reachable and within the leg's joint limits.
    """
    p = np.asarray(p, dtype=np.float64)
    if p.ndim not in (2, 3) or p.shape[0] != len(LEGS) or p.shape[-1] != 3:
        raise ValueError(f"p must have shape (4, 3) or (4, N, 3) (legs {LEGS}), got {p.shape}")
    single = p.ndim == 2
    points = p[:, None] if single else p
    reference = leg_kinematics("LF")
    hips, mirror, signs = _leg_mirrors()
    mirrored = reference.hip + (points - hips) * mirror
    q, ok = reference.inverse(mirrored.reshape(-1, 3))
    q = q.reshape(points.shape) * signs
    ok = ok.reshape(points.shape[:2])
    return (q[:, 0], ok[:, 0]) if single else (q, ok)
