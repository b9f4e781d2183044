"""ANYmal C in PyBullet: loading a foot variant, joint position control, passive sole springs.

Facts this module handles (measured here):

- The URDF's ``base`` link has no ``<inertial>``; PyBullet would give it 1 kg and a unit
  inertia. The variants (:mod:`replicate.sim.feet`) give it 1e-3 kg; the real base mass is in
  its fixed children (``base_inertia``, shells, ...), merged into it on loading
  (``URDF_MERGE_FIXED_LINKS``: 77 links -> 12 joints, twice as fast), so the total matches
  Pinocchio's 52.13 kg (tested).
- Actuated joints (HAA, HFE, KFE) run PyBullet's position control capped at the URDF's 80 N m.
- Passive sole joints (:data:`replicate.sim.feet.SPRINGS`) have their motors disabled and get
  ``tau = -k q - d qdot`` as explicit torques before every step.
- Only touching contact points go to the solver (:data:`CONTACT_PROCESSING_THRESHOLD`).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from replicate.kinematics.model import JOINTS, LEGS, leg_kinematics
from replicate.sim.feet import foot_urdf, passive_joint_spring

#: Position control: the URDF's effort limit [N m] and PyBullet's (dimensionless) PD gains.
MAX_TORQUE = 80.0
POSITION_GAIN = 1.0
VELOCITY_GAIN = 1.0
#: Base height at which the robot is spawned above the ground under its feet [m].
SPAWN_HEIGHT = 0.545
#: Coulomb friction of feet and terrain.
FRICTION = 0.8
#: Contact points are handed to the solver only once they touch (distance <= 0). PyBullet's
#: default also solves every speculative point within the 2 cm breaking threshold: on the 1 cm
#: heightfield three of four sole contact points are such (measured here), and skipping them
#: doubles the flat and soft feet's simulation speed. At 1 ms a foot moving 0.5 m/s travels
#: 0.5 mm per step, far less than the 8 mm sole spheres, so nothing tunnels.
CONTACT_PROCESSING_THRESHOLD = 0.0


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence C-level stdout (PyBullet's URDF importer) for the duration."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real stdout (e.g. a notebook kernel)
        fd = None
    if fd is None:
        yield
        return
    saved = os.dup(fd)
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), fd)
        try:
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, fd)
            os.close(saved)


@dataclass(frozen=True)
class BaseState:
    """The base's pose and twist in the world frame."""

    position: np.ndarray  # (3,) [m]
    quaternion: np.ndarray  # (4,) x, y, z, w
    rpy: np.ndarray  # (3,) roll, pitch, yaw [rad]
    linear_velocity: np.ndarray  # (3,) [m/s]
    angular_velocity: np.ndarray  # (3,) [rad/s]

    @property
    def rotation(self) -> np.ndarray:
        return np.array(pb.getMatrixFromQuaternion(self.quaternion)).reshape(3, 3)


class Robot:
    """One ANYmal C with ``foot`` in a PyBullet client.

    Parameters
    ----------
    client : int
        The PyBullet physics client.
    foot : {"ball", "flat", "soft"}
        Which foot variant (:func:`replicate.sim.feet.foot_urdf`).
    position : (3,) sequence
        Spawn position of the base [m].
    yaw : float
        Spawn heading [rad].
    """

    def __init__(self, client: int, foot: str, position, yaw: float = 0.0) -> None:
        self.client, self.foot = client, foot
        quaternion = pb.getQuaternionFromEuler((0.0, 0.0, yaw))
        with _quiet():  # PyBullet prints every merged link to stdout
            self.id = pb.loadURDF(
                str(foot_urdf(foot)),
                list(position),
                quaternion,
                flags=pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_MERGE_FIXED_LINKS,
                physicsClientId=client,
            )
        info = pb.getDynamicsInfo(self.id, -1, physicsClientId=client)
        self._com_to_link = pb.invertTransform(info[3], info[4])
        names, links = {}, {}
        for j in range(pb.getNumJoints(self.id, physicsClientId=client)):
            info = pb.getJointInfo(self.id, j, physicsClientId=client)
            names[info[1].decode()] = j
            links[info[12].decode()] = j
        self.joint_index = names
        self.actuated = np.array([[names[f"{leg}_{j}"] for j in JOINTS] for leg in LEGS])  # (4, 3)
        springs = {j: passive_joint_spring(n) for n, j in names.items()}
        self.passive = [(j, s) for j, s in springs.items() if s is not None]
        self.passive_ids = [j for j, _ in self.passive]
        self._k = np.array([s.stiffness for _, s in self.passive])
        self._d = np.array([s.damping for _, s in self.passive])
        self.kinematics = {leg: leg_kinematics(leg) for leg in LEGS}
        contact_links = {"ball": ("SHANK",), "flat": ("SOLE",), "soft": ("SOLE", "TOE", "HEEL")}
        self.contact_links = {
            leg: tuple(links[f"{leg}_{name}"] for name in contact_links[foot]) for leg in LEGS
        }
        self._leg_of_link = {link: leg for leg, ids in self.contact_links.items() for link in ids}
        for link in [-1, *range(pb.getNumJoints(self.id, physicsClientId=client))]:
            pb.changeDynamics(
                self.id,
                link,
                lateralFriction=FRICTION,
                contactProcessingThreshold=CONTACT_PROCESSING_THRESHOLD,
                physicsClientId=client,
            )
        if self.passive_ids:
            pb.setJointMotorControlArray(
                self.id,
                self.passive_ids,
                pb.VELOCITY_CONTROL,
                forces=[0.0] * len(self.passive_ids),
                physicsClientId=client,
            )
        self._body_links = {-1} | {
            links[f"{leg}_{name}"] for leg in LEGS for name in ("HIP", "THIGH")
        }
        self.mass = sum(
            pb.getDynamicsInfo(self.id, link, physicsClientId=client)[0]
            for link in [-1, *range(pb.getNumJoints(self.id, physicsClientId=client))]
        )

    # ----------------------------------------------------------------------------- state
    def reset_joints(self, q: np.ndarray) -> None:
        """Set the actuated joints to ``q (4, 3)`` instantly (zero velocity)."""
        for leg_ids, leg_q in zip(self.actuated, np.asarray(q), strict=True):
            for j, value in zip(leg_ids, leg_q, strict=True):
                pb.resetJointState(self.id, int(j), float(value), 0.0, physicsClientId=self.client)

    def joint_positions(self) -> np.ndarray:
        """Actuated joint angles ``(4, 3)`` [rad]."""
        states = pb.getJointStates(self.id, self.actuated.ravel().tolist(), self.client)
        return np.array([s[0] for s in states]).reshape(4, 3)

    def base_state(self) -> BaseState:
        """The base *link* frame (PyBullet reports the base's centre-of-mass frame, which the
        merged links moved 1.6 cm from the link origin)."""
        com, com_q = pb.getBasePositionAndOrientation(self.id, self.client)
        position, quaternion = pb.multiplyTransforms(com, com_q, *self._com_to_link)
        linear, angular = pb.getBaseVelocity(self.id, self.client)
        return BaseState(
            position=np.array(position),
            quaternion=np.array(quaternion),
            rpy=np.array(pb.getEulerFromQuaternion(quaternion)),
            linear_velocity=np.array(linear),
            angular_velocity=np.array(angular),
        )

    def foot_positions(
        self, base: BaseState | None = None, q: np.ndarray | None = None
    ) -> np.ndarray:
        """World positions ``(4, 3)`` of the FOOT frames (legs in ``LEGS`` order) [m], by the
        kinematics from the measured base pose and joint angles (or those given)."""
        base = base or self.base_state()
        q = self.joint_positions() if q is None else q
        local = np.stack(
            [self.kinematics[leg].forward(q[k][None])[0] for k, leg in enumerate(LEGS)]
        )
        return base.position + local @ base.rotation.T

    def hip_positions(self, base: BaseState | None = None) -> np.ndarray:
        """World positions ``(4, 3)`` of the hips (HAA joint origins) [m]."""
        base = base or self.base_state()
        local = np.stack([self.kinematics[leg].hip for leg in LEGS])
        return base.position + local @ base.rotation.T

    def centre_of_mass(self) -> np.ndarray:
        """The whole robot's centre of mass in the world frame [m]."""
        n = pb.getNumJoints(self.id, physicsClientId=self.client)
        states = pb.getLinkStates(self.id, list(range(n)), physicsClientId=self.client)
        masses = np.array(
            [pb.getDynamicsInfo(self.id, k, physicsClientId=self.client)[0] for k in range(-1, n)]
        )
        base_com = pb.getBasePositionAndOrientation(self.id, self.client)[0]
        positions = np.array([base_com, *[s[0] for s in states]])
        return (masses[:, None] * positions).sum(axis=0) / masses.sum()

    def contact_forces(self, terrain: int) -> np.ndarray:
        """Total normal force ``(4,)`` [N] between each leg's foot links and ``terrain``."""
        force = np.zeros(len(LEGS))
        for contact in pb.getContactPoints(self.id, terrain, physicsClientId=self.client):
            leg = self._leg_of_link.get(contact[3])
            if leg is not None:
                force[LEGS.index(leg)] += contact[9]
        return force

    def contact_centroids(self, terrain: int) -> np.ndarray:
        """Mean terrain-side contact point ``(4, 3)`` of each leg's foot [m] (NaN: no contact)."""
        sums, counts = np.zeros((len(LEGS), 3)), np.zeros(len(LEGS))
        for contact in pb.getContactPoints(self.id, terrain, physicsClientId=self.client):
            leg = self._leg_of_link.get(contact[3])
            if leg is not None:
                k = LEGS.index(leg)
                sums[k] += contact[6]
                counts[k] += 1
        with np.errstate(invalid="ignore"):
            return np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], np.nan)

    def body_contact(self, terrain: int) -> bool:
        """Whether the base, a hip or a thigh touches ``terrain`` (a fall)."""
        for contact in pb.getContactPoints(self.id, terrain, physicsClientId=self.client):
            if contact[3] in self._body_links:
                return True
        return False

    # ----------------------------------------------------------------------------- control
    def command(self, q: np.ndarray) -> None:
        """Joint position targets ``q (4, 3)`` for the actuated joints, torques capped."""
        ids = self.actuated.ravel().tolist()
        pb.setJointMotorControlArray(
            self.id,
            ids,
            pb.POSITION_CONTROL,
            targetPositions=np.asarray(q, dtype=float).ravel().tolist(),
            forces=[MAX_TORQUE] * len(ids),
            positionGains=[POSITION_GAIN] * len(ids),
            velocityGains=[VELOCITY_GAIN] * len(ids),
            physicsClientId=self.client,
        )

    def apply_springs(self) -> None:
        """Explicit spring-damper torques on the passive sole joints (call before each step)."""
        if not self.passive_ids:
            return
        states = pb.getJointStates(self.id, self.passive_ids, self.client)
        q = np.array([s[0] for s in states])
        qd = np.array([s[1] for s in states])
        pb.setJointMotorControlArray(
            self.id,
            self.passive_ids,
            pb.TORQUE_CONTROL,
            forces=(-self._k * q - self._d * qd).tolist(),
            physicsClientId=self.client,
        )

    def passive_positions(self) -> dict[str, float]:
        """Angles of the passive sole joints by name [rad]."""
        states = pb.getJointStates(self.id, self.passive_ids, self.client)
        names = {j: n for n, j in self.joint_index.items()}
        return {names[j]: s[0] for j, s in zip(self.passive_ids, states, strict=True)}
