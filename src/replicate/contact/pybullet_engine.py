"""The grip bench in PyBullet: the walk's own contact model.

The rig (:mod:`replicate.contact.rig`) is loaded from its URDF with a fixed base, the terrain is
built by :func:`replicate.sim.world.load_terrain` (the walk's heightfield body, friction 1.0),
and the solver runs as the walk's does: :data:`replicate.sim.walk_config.TIME_STEP`,
:data:`replicate.sim.walk_config.SOLVER_ITERATIONS`, contact points solved once they touch
(:data:`replicate.sim.robot.CONTACT_PROCESSING_THRESHOLD`). The foot's links get lateral
friction ``mu``; Bullet multiplies it by the terrain's 1.0, so the pair's Coulomb coefficient is
``mu``. Every joint is torque driven (PyBullet's default velocity motors off); gravity is off,
the bench applies the load itself.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from replicate.contact.rig import Rig
from replicate.paths import cache_dir
from replicate.sim.robot import CONTACT_PROCESSING_THRESHOLD
from replicate.sim.walk_config import SOLVER_ITERATIONS, TIME_STEP
from replicate.sim.world import Heightfield, load_terrain
from replicate.storage import atomic_write_bytes

__all__ = ["PyBulletBench"]


class PyBulletBench:
    """One rig on one terrain in a DIRECT PyBullet client (see the module docstring)."""

    name = "pybullet"
    dt = TIME_STEP

    def __init__(self, rig: Rig, field: Heightfield, mu: float) -> None:
        path = cache_dir() / "urdf" / f"grip_bench_{rig.digest}.urdf"
        if not path.is_file():
            atomic_write_bytes(path, rig.urdf.encode())
        self.client = pb.connect(pb.DIRECT)
        pb.setGravity(0, 0, 0, physicsClientId=self.client)
        pb.setTimeStep(TIME_STEP, physicsClientId=self.client)
        pb.setPhysicsEngineParameter(
            numSolverIterations=SOLVER_ITERATIONS, physicsClientId=self.client
        )
        self.terrain = load_terrain(self.client, field)
        self.body = pb.loadURDF(
            str(path),
            useFixedBase=True,
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=self.client,
        )
        joints, links = {}, {}
        for j in range(pb.getNumJoints(self.body, physicsClientId=self.client)):
            info = pb.getJointInfo(self.body, j, physicsClientId=self.client)
            links[info[12].decode()] = j
            if info[2] != pb.JOINT_FIXED:
                joints[info[1].decode()] = j
        self.joints = tuple(joints)
        self._ids = list(joints.values())
        self._links = links
        self._contact = {links[name] for name in rig.contact_links}
        for link in range(-1, pb.getNumJoints(self.body, physicsClientId=self.client)):
            pb.changeDynamics(
                self.body,
                link,
                lateralFriction=float(mu) if link in self._contact else 0.0,
                contactProcessingThreshold=CONTACT_PROCESSING_THRESHOLD,
                physicsClientId=self.client,
            )
        pb.setJointMotorControlArray(
            self.body,
            self._ids,
            pb.VELOCITY_CONTROL,
            forces=[0.0] * len(self._ids),
            physicsClientId=self.client,
        )
        self._collisions = self._sphere_offsets()

    def _sphere_offsets(self) -> list[tuple[int, np.ndarray, float]]:
        """(link, centre in the link frame, radius) of every collision sphere of the foot."""
        out = []
        for link in sorted(self._contact):
            for shape in pb.getCollisionShapeData(self.body, link, physicsClientId=self.client):
                if shape[2] == pb.GEOM_SPHERE:
                    out.append((link, np.array(shape[5]), float(shape[3][0])))
        return out

    def set_positions(self, q: dict[str, float]) -> None:
        for name, value in q.items():
            index = self._ids[self.joints.index(name)]
            pb.resetJointState(self.body, index, value, 0.0, physicsClientId=self.client)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        states = pb.getJointStates(self.body, self._ids, physicsClientId=self.client)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def step(self, forces: np.ndarray) -> None:
        """One time step with generalised forces ``forces`` (:attr:`joints` order)."""
        pb.setJointMotorControlArray(
            self.body,
            self._ids,
            pb.TORQUE_CONTROL,
            forces=np.asarray(forces, dtype=float).tolist(),
            physicsClientId=self.client,
        )
        pb.stepSimulation(physicsClientId=self.client)

    def link_pose(self, link: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of ``link``'s frame."""
        state = pb.getLinkState(
            self.body, self._links[link], computeForwardKinematics=True, physicsClientId=self.client
        )
        rotation = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.array(state[4]), rotation

    def spheres(self) -> tuple[np.ndarray, np.ndarray]:
        """World centres ``(n, 3)`` and radii ``(n,)`` of the foot's collision spheres."""
        centres, radii = [], []
        for link, offset, radius in self._collisions:
            state = pb.getLinkState(
                self.body, link, computeForwardKinematics=True, physicsClientId=self.client
            )
            # getCollisionShapeData's offsets are from the link's centre of mass
            rotation = np.array(pb.getMatrixFromQuaternion(state[1])).reshape(3, 3)
            centres.append(np.array(state[0]) + rotation @ offset)
            radii.append(radius)
        return np.array(centres), np.array(radii)

    def contacts(self) -> tuple[int, float]:
        """Contact points between the foot and the terrain, and their total normal force [N]."""
        points = pb.getContactPoints(self.body, self.terrain, physicsClientId=self.client)
        return len(points), float(sum(p[9] for p in points))

    def save(self) -> int:
        return pb.saveState(physicsClientId=self.client)

    def restore(self, state: int) -> None:
        pb.restoreState(stateId=state, physicsClientId=self.client)

    def close(self) -> None:
        if pb.isConnected(self.client):
            pb.disconnect(self.client)
