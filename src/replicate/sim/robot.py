"""ANYmal C in PyBullet: loading a foot variant, compliant joint control, passive sole springs.

Facts this module handles (measured here):

- The URDF's ``base`` link has no ``<inertial>``; PyBullet would give it 1 kg and a unit
  inertia. The variants (:mod:`replicate.sim.feet`) give it 1e-3 kg; the real base mass is in
  its fixed children (``base_inertia``, shells, ...), merged into it on loading
  (``URDF_MERGE_FIXED_LINKS``: 77 links -> 12 joints, twice as fast), so the total matches
  Pinocchio's 52.13 kg (tested).
- Actuated joints (HAA, HFE, KFE) are torque controlled, every physics step, by a joint
  impedance with a static feed-forward (:meth:`Robot.apply_torques`):
  ``tau = K_p (q* - q) + K_d (qdot* - qdot) + g(q) - sum_i J_i^T f_i``, capped at the URDF's
  80 N m, with ``K_p = 300 N m/rad`` and ``K_d = 15 N m s/rad`` (:data:`STIFFNESS`,
  :data:`DAMPING`), ``g`` the legs' gravity torques (Pinocchio, the base's orientation
  measured) and ``f_i`` the stance feet's share of the robot's weight (:func:`stance_forces`).
  The joints are compliant: a foothold higher or lower than planned tilts the base instead of
  being fought by rigid servos.
- Passive sole joints (:data:`replicate.sim.feet.SPRINGS`) have their motors disabled and get
  ``tau = -k q - d qdot`` as explicit torques in the same call.
- Only touching contact points go to the solver (:data:`CONTACT_PROCESSING_THRESHOLD`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

from replicate.environ import quiet_stdout
from replicate.kinematics.model import JOINTS, LEGS, leg_kinematics, robot_model
from replicate.sim.feet import (
    ANKLE_HEIGHT,
    CONTACT_OFFSET,
    SOFT_HALVES,
    foot_urdf,
    passive_joint_spring,
)
from replicate.sim.joint_control import TrackingError, stance_forces

__all__ = [
    "CONTACT_PROCESSING_THRESHOLD",
    "FRICTION",
    "MAX_TORQUE",
    "SPAWN_HEIGHT",
    "Anchor",
    "BaseState",
    "Robot",
    "TrackingError",
    "stance_forces",
]

#: The URDF's effort limit of the actuated joints [N m].
MAX_TORQUE = 80.0
#: Joint impedance: stiffness [N m/rad] and damping [N m s/rad]. Chosen by measurement on flat
#: ground (1 m crawls, environment.md): legged_gym's ANYmal C gains (80, 2; tuned for a policy
#: that compensates their lag) let the swing lag 17 deg and the stance feet slip 2.3 cm on
#: average; 300 / 15 is the softest pair tried (80/2, 200/4-10, 300/15, 400/6-20, 800/10) with
#: slips <= 0.5 cm on average for every foot.
STIFFNESS, DAMPING = 300.0, 15.0
#: Base height at which the robot is spawned above the ground under its feet [m].
SPAWN_HEIGHT = 0.545
#: Coulomb friction of the robot's links, the feet's by default (with the terrain's 1.0, the
#: foot-terrain pair's mu; a walk sets the feet's own, ``WalkConfig.friction``).
FRICTION = 0.8
#: Contact points are handed to the solver only once they touch (distance <= 0). PyBullet's
#: default also solves every speculative point within the 2 cm breaking threshold: on the 1 cm
#: heightfield three of four sole contact points are such (measured here), and skipping them
#: doubles the flat and soft feet's simulation speed. At 2 ms a foot moving 0.5 m/s travels
#: 1 mm per step, far less than the 12 mm sole spheres, so nothing tunnels.
CONTACT_PROCESSING_THRESHOLD = 0.0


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


@dataclass(frozen=True)
class Anchor:
    """A foot's contact with the terrain as a material point of the foot: its link, the point
    in the link's frame and in the world [m], the contact normal (world, unit, from the terrain
    to the foot) and the normal force [N]."""

    link: int
    local: np.ndarray
    world: np.ndarray
    normal: np.ndarray
    force: float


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
    friction : float
        Coulomb friction of the feet's contact links (the ball's shank, the soles): with the
        terrain's 1.0 (:data:`replicate.sim.world.TERRAIN_FRICTION`; Bullet multiplies the two
        bodies' coefficients) the foot-terrain pair's mu. Every other link keeps
        :data:`FRICTION`.
    """

    def __init__(
        self, client: int, foot: str, position, yaw: float = 0.0, friction: float = FRICTION
    ) -> None:
        self.client, self.foot = client, foot
        quaternion = pb.getQuaternionFromEuler((0.0, 0.0, yaw))
        with quiet_stdout():  # PyBullet prints every merged link to stdout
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
        contact_links = {"ball": ("SHANK",), "flat": ("SOLE",), "soft": ("SOLE", *SOFT_HALVES)}
        self.contact_links = {
            leg: tuple(links[f"{leg}_{name}"] for name in contact_links[foot]) for leg in LEGS
        }
        self._leg_of_link = {link: leg for leg, ids in self.contact_links.items() for link in ids}
        feet = {link for ids in self.contact_links.values() for link in ids}
        self.friction = float(friction)
        for link in [-1, *range(pb.getNumJoints(self.id, physicsClientId=client))]:
            pb.changeDynamics(
                self.id,
                link,
                lateralFriction=self.friction if link in feet else FRICTION,
                contactProcessingThreshold=CONTACT_PROCESSING_THRESHOLD,
                physicsClientId=client,
            )
        # Every joint torque controlled: PyBullet's default velocity motors off.
        self._torque_ids = [*self.actuated.ravel().tolist(), *self.passive_ids]
        pb.setJointMotorControlArray(
            self.id,
            self._torque_ids,
            pb.VELOCITY_CONTROL,
            forces=[0.0] * len(self._torque_ids),
            physicsClientId=client,
        )
        self.shank_links = {leg: links[f"{leg}_SHANK"] for leg in LEGS}
        self.sole_links = [links[f"{leg}_SOLE"] for leg in LEGS] if foot != "ball" else []
        self._leg_links = {
            leg: tuple(sorted({self.shank_links[leg], *self.contact_links[leg]})) for leg in LEGS
        }
        self._model = self._model_with_soles(robot_model())
        self._data = self._model.createData()
        self._q_index = np.array([self.kinematics[leg].q_index for leg in LEGS])  # (4, 3)
        self._foot_frames = [self._model.getFrameId(f"{leg}_FOOT") for leg in LEGS]
        self.q_target = np.zeros((4, 3))
        self.qd_target = np.zeros((4, 3))
        self.tau_feedforward = np.zeros((4, 3))
        self.tracking = TrackingError()
        self._body_links = {-1} | {
            links[f"{leg}_{name}"] for leg in LEGS for name in ("HIP", "THIGH")
        }
        self._link_masses = np.array(  # base first, then every link
            [
                pb.getDynamicsInfo(self.id, link, physicsClientId=client)[0]
                for link in [-1, *range(pb.getNumJoints(self.id, physicsClientId=client))]
            ]
        )
        self.mass = float(self._link_masses.sum())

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

    def sole_points(self, base: BaseState | None = None) -> np.ndarray:
        """World positions ``(4, 3)`` of the point each foot stands on [m]: the ball's lowest
        point (the FOOT frame, rigid on the shank, minus the contact offset), the sole's bottom
        centre for the soled feet (their FOOT frame rides on the ankle above it and moves as the
        leg turns over a sole that does not move). Its drift during a stance is the foot's slip;
        it is what the planner's foothold is for."""
        if not self.sole_links:
            return self.foot_positions(base) - np.array([0.0, 0.0, CONTACT_OFFSET])
        states = pb.getLinkStates(self.id, self.sole_links, physicsClientId=self.client)
        below = np.array([0.0, 0.0, -(ANKLE_HEIGHT + CONTACT_OFFSET)])
        return np.array(
            [
                np.array(s[4]) + np.array(pb.getMatrixFromQuaternion(s[5])).reshape(3, 3) @ below
                for s in states
            ]
        )

    def contact_anchors(self, terrain: int) -> list[list[Anchor]]:
        """Per leg (``LEGS`` order), its foot's contacts with ``terrain`` now, as material
        points (:class:`Anchor`). Moved by :meth:`anchor_slide`, they give the foot's sliding
        at its contacts, not the travel of a point that rolls (a ball) or rocks (a sole)."""
        out: list[list[Anchor]] = [[] for _ in LEGS]
        contacts = [
            c
            for c in pb.getContactPoints(self.id, terrain, physicsClientId=self.client)
            if c[3] in self._leg_of_link and c[9] > 0
        ]
        frames = self._link_frames(sorted({c[3] for c in contacts}))
        for c in contacts:
            origin, rotation = frames[c[3]]
            world = np.array(c[5])
            anchor = Anchor(c[3], rotation.T @ (world - origin), world, np.array(c[7]), c[9])
            out[LEGS.index(self._leg_of_link[c[3]])].append(anchor)
        return out

    def anchor_slide(self, anchors: list[list[Anchor]]) -> np.ndarray:
        """Per leg ``(4, 3)`` [m]: how far the material points of :meth:`contact_anchors` have
        moved since, along the terrain (the component along the contact normal removed), the
        normal-force-weighted mean over the leg's contacts; zero for a leg without contacts."""
        out = np.zeros((len(LEGS), 3))
        frames = self._link_frames(sorted({a.link for leg in anchors for a in leg}))
        for k, leg in enumerate(anchors):
            if not leg:
                continue
            steps, forces = [], []
            for a in leg:
                origin, rotation = frames[a.link]
                step = origin + rotation @ a.local - a.world
                steps.append(step - (step @ a.normal) * a.normal)
                forces.append(a.force)
            out[k] = np.average(np.array(steps), axis=0, weights=forces)
        return out

    def _link_frames(self, links: list[int]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Each link's frame origin and rotation (world)."""
        if not links:
            return {}
        states = pb.getLinkStates(self.id, links, physicsClientId=self.client)
        return {
            link: (np.array(s[4]), np.array(pb.getMatrixFromQuaternion(s[5])).reshape(3, 3))
            for link, s in zip(links, states, strict=True)
        }

    def level_sole_points(self, base: BaseState | None = None) -> np.ndarray:
        """World positions ``(4, 3)`` [m] where each sole's bottom centre is once the sole lies
        level under its ankle: the ankle's centre (the SOLE link's origin, on the ankle axes)
        minus the sole's height below it. A sole hanging in swing is tilted on its ankle and
        rolls level when it lands; this, not :meth:`sole_points` of the hanging sole, is the
        point the swing aims at the foothold. The ball's contact point is rigid: its
        :meth:`sole_points`."""
        if not self.sole_links:
            return self.sole_points(base)
        states = pb.getLinkStates(self.id, self.sole_links, physicsClientId=self.client)
        below = np.array([0.0, 0.0, ANKLE_HEIGHT + CONTACT_OFFSET])
        return np.array([np.array(s[4]) for s in states]) - below

    def hip_positions(self, base: BaseState | None = None) -> np.ndarray:
        """World positions ``(4, 3)`` of the hips (HAA joint origins) [m]."""
        base = base or self.base_state()
        local = np.stack([self.kinematics[leg].hip for leg in LEGS])
        return base.position + local @ base.rotation.T

    def centre_of_mass(self) -> np.ndarray:
        """The whole robot's centre of mass in the world frame [m]."""
        n = pb.getNumJoints(self.id, physicsClientId=self.client)
        states = pb.getLinkStates(self.id, list(range(n)), physicsClientId=self.client)
        masses = self._link_masses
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

    def body_contact(self, terrain: int) -> bool:
        """Whether the base, a hip or a thigh touches ``terrain`` (a fall)."""
        for contact in pb.getContactPoints(self.id, terrain, physicsClientId=self.client):
            if contact[3] in self._body_links:
                return True
        return False

    # ----------------------------------------------------------------------------- control
    def command(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Joint targets ``q (4, 3)`` [rad] (and velocities ``qd`` [rad/s], default zero) for the
        impedance of :meth:`apply_torques`."""
        self.q_target = np.array(q, dtype=float).reshape(4, 3)
        self.qd_target = np.zeros((4, 3)) if qd is None else np.array(qd, dtype=float)

    def feedforward(
        self,
        base: BaseState,
        q: np.ndarray,
        load: np.ndarray,
        qdd: np.ndarray | None = None,
    ) -> None:
        """Set the feed-forward torques ``g(q) - sum_i J_i^T f_i + M_ll(q) qdd*_l``
        (:meth:`apply_torques`) for the measured base orientation and joint angles ``q (4, 3)``,
        with each leg carrying the share of the weight :func:`stance_forces` gives for its
        ``load`` weight in [0, 1] (1: full stance, 0: swing). ``qdd (4, 3)`` [rad/s^2]: the
        commanded joint accelerations, turned into torques by each leg's own block of the
        joint-space inertia (the legs on a fixed base, soles included): the swing's inertial
        feed-forward, without which the impedance lags a swinging foot by centimetres."""
        import pinocchio as pin

        model, data = self._model, self._data
        rotation = base.rotation
        configuration = self._configuration(q)
        model.gravity.linear = rotation.T @ np.array([0.0, 0.0, -9.81])
        gravity = pin.computeGeneralizedGravity(model, data, configuration)
        pin.computeJointJacobians(model, data, configuration)
        pin.updateFramePlacements(model, data)
        com = self.model_com()  # on the kinematics computeJointJacobians just ran
        feet = np.array([data.oMf[f].translation for f in self._foot_frames])  # base frame
        forces = stance_forces((feet - com) @ rotation.T, self.mass * 9.81, load)  # world z
        tau = gravity[self._q_index]  # (4, 3)
        if qdd is not None and np.any(qdd):
            inertia = pin.crba(model, data, configuration)  # upper triangle
            for k, index in enumerate(self._q_index):
                block = np.triu(inertia[np.ix_(index, index)])
                tau[k] += (block + np.triu(block, 1).T) @ qdd[k]
        world_aligned = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for k, frame in enumerate(self._foot_frames):
            if forces[k] > 0:
                jacobian = pin.getFrameJacobian(model, data, frame, world_aligned)[:3]
                force = rotation.T @ np.array([0.0, 0.0, forces[k]])  # on the foot, base frame
                tau[k] -= jacobian[:, self._q_index[k]].T @ force
        self.tau_feedforward = tau

    def model_com(self, q: np.ndarray | None = None) -> np.ndarray:
        """The centre of mass in the base frame ``(3,)`` [m] of joint angles ``q (4, 3)`` by the
        URDF's model (Pinocchio, with the feet variants' sole links, :meth:`_model_with_soles`);
        without ``q``, of the configuration whose kinematics the model's data holds (the last
        :meth:`feedforward`'s)."""
        import pinocchio as pin

        model, data = self._model, self._data
        if q is None:
            legs_com = pin.centerOfMass(model, data, pin.KinematicLevel.POSITION, False)
        else:
            legs_com = pin.centerOfMass(model, data, self._configuration(q), False)
        base = model.inertias[0]
        return (base.mass * base.lever + data.mass[0] * legs_com) / (base.mass + data.mass[0])

    def _model_with_soles(self, model):
        """A copy of the URDF's Pinocchio ``model`` with each leg's sole links (the flat and
        soft variants' ankle, sole and halves, :mod:`replicate.sim.feet`) appended rigidly to
        its shank at their rest placement, as PyBullet holds them: their mass and inertia enter
        the gravity, inertia and centre-of-mass terms. The ball variant adds nothing."""
        import pinocchio as pin

        model = pin.Model(model)
        client = self.client
        for leg in LEGS:
            shank = self.shank_links[leg]
            frame = pb.getLinkState(self.id, shank, physicsClientId=client)
            to_shank = pb.invertTransform(frame[4], frame[5])
            joint = model.getJointId(f"{leg}_KFE")
            for link in self._sole_links_of(shank):
                mass, _, diagonal = pb.getDynamicsInfo(self.id, link, physicsClientId=client)[:3]
                state = pb.getLinkState(self.id, link, physicsClientId=client)
                # the link's inertial frame (its centre of mass and principal axes) in the shank's
                position, orientation = pb.multiplyTransforms(*to_shank, state[0], state[1])
                rotation = np.array(pb.getMatrixFromQuaternion(orientation)).reshape(3, 3)
                inertia = rotation @ np.diag(diagonal) @ rotation.T
                body = pin.Inertia(mass, np.zeros(3), inertia)
                model.appendBodyToJoint(joint, body, pin.SE3(np.eye(3), np.array(position)))
        return model

    def _sole_links_of(self, shank: int) -> list[int]:
        """The links below a shank (the passive sole's), by PyBullet's parent indices."""
        children, frontier = [], [shank]
        n = pb.getNumJoints(self.id, physicsClientId=self.client)
        parents = [pb.getJointInfo(self.id, j, physicsClientId=self.client)[16] for j in range(n)]
        while frontier:
            parent = frontier.pop()
            below = [j for j in range(n) if parents[j] == parent]
            children += below
            frontier += below
        return children

    def _configuration(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio's configuration vector of the actuated joint angles ``q (4, 3)``."""
        configuration = np.zeros(self._model.nq)
        configuration[self._q_index.ravel()] = np.asarray(q).ravel()
        return configuration

    def apply_torques(self) -> None:
        """The joint impedance on the actuated joints and the springs on the passive ones, as
        torques for the next physics step (call before every ``stepSimulation``)."""
        states = pb.getJointStates(self.id, self._torque_ids, self.client)
        q = np.array([s[0] for s in states])
        qd = np.array([s[1] for s in states])
        qa, qda = q[:12].reshape(4, 3), qd[:12].reshape(4, 3)
        error = self.q_target - qa
        tau = STIFFNESS * error + DAMPING * (self.qd_target - qda) + self.tau_feedforward
        self.tracking.add(error)
        torques = np.minimum(np.maximum(tau, -MAX_TORQUE), MAX_TORQUE).ravel()
        if self.passive_ids:
            torques = np.concatenate([torques, -self._k * q[12:] - self._d * qd[12:]])
        pb.setJointMotorControlArray(
            self.id,
            self._torque_ids,
            pb.TORQUE_CONTROL,
            forces=torques.tolist(),
            physicsClientId=self.client,
        )

    def leg_contacts(self, terrain: int, leg: str) -> list[tuple]:
        """PyBullet's contact points between ``leg``'s shank and foot links and ``terrain``."""
        points: list[tuple] = []
        for link in self._leg_links[leg]:
            points += pb.getContactPoints(
                self.id, terrain, linkIndexA=link, physicsClientId=self.client
            )
        return points

    def leg_force(self, terrain: int, leg: str) -> float:
        """Total normal force [N] between ``leg``'s foot links and ``terrain``."""
        return float(
            sum(c[9] for c in self.leg_contacts(terrain, leg) if c[3] in self.contact_links[leg])
        )

    def passive_positions(self) -> dict[str, float]:
        """Angles of the passive sole joints by name [rad]."""
        states = pb.getJointStates(self.id, self.passive_ids, self.client)
        names = {j: n for n, j in self.joint_index.items()}
        return {names[j]: s[0] for j, s in zip(self.passive_ids, states, strict=True)}
