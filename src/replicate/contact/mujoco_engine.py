"""The grip bench in MuJoCo: the same rig, the same terrain, another contact model.

The rig's URDF (:mod:`replicate.contact.rig`) is read by MuJoCo's own URDF importer (visual
geometry dropped, the collision spheres kept), so links, masses, joint limits and spheres are
the PyBullet bench's; the terrain is an ``hfield`` geom over the same heights (MuJoCo's ``nrow``
runs along y, ``ncol`` along x; the heights are stored normalised to ``[0, 1]`` and scaled by
``size[2]``). The passive joints' springs are applied by the bench in both engines as the same
explicit torques, so MuJoCo's own joint stiffness is left at 0.

Contact parameters (environment.md): the time step is the walk's :data:`TIME_STEP`; elliptic
friction cones (``cone="elliptic"``), ``condim = 3`` (sliding friction only, no torsional or
rolling friction: PyBullet's feet have none either), the friction coefficient ``mu`` on both
the foot's spheres and the terrain (MuJoCo combines a pair's by the maximum, so the pair's is
``mu``), :data:`IMPRATIO` (MuJoCo's ratio of frictional to normal constraint impedance: above 1
it makes static friction harder, less creep below the Coulomb limit), MuJoCo's default
``solref`` (0.02 s, damping ratio 1) and ``solimp`` (0.9, 0.95, 1 mm), the Newton solver.
Collisions: the foot's spheres with the terrain only (``contype`` 1 / ``conaffinity`` 0 on the
spheres, 0 / 1 on the terrain). Gravity is off; the bench applies the load.
"""

from __future__ import annotations

import mujoco
import numpy as np

from replicate.contact.rig import Rig
from replicate.sim.walk import TIME_STEP
from replicate.sim.world import Heightfield

__all__ = ["IMPRATIO", "MuJoCoBench"]

#: MuJoCo's ``impratio`` for the bench (measured: the Coulomb checks of tests/test_contact.py).
IMPRATIO = 100.0


class MuJoCoBench:
    """One rig on one terrain in MuJoCo (see the module docstring)."""

    name = "mujoco"
    dt = TIME_STEP

    def __init__(self, rig: Rig, field: Heightfield, mu: float) -> None:
        spec = mujoco.MjSpec.from_string(rig.urdf)
        spec.compiler.fusestatic = False  # keep every link a body (the URDF's fixed joints)
        spec.option.timestep = TIME_STEP
        spec.option.gravity = [0.0, 0.0, 0.0]
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = IMPRATIO
        for geom in spec.geoms:
            geom.contype, geom.conaffinity, geom.condim = 1, 0, 3
            geom.friction = [float(mu), 0.0, 0.0]
        heights = field.heights
        low, span = float(heights.min()), max(float(np.ptp(heights)), 1e-4)
        (sx, sy), r = field.shape, field.resolution
        (xa, xb), (ya, yb) = field.extent
        spec.add_hfield(
            name="terrain",
            size=[(sx - 1) * r / 2, (sy - 1) * r / 2, span, 0.05],
            nrow=sy,
            ncol=sx,
            userdata=((heights.T - low) / span).ravel().tolist(),
        )
        spec.worldbody.add_geom(
            name="terrain",
            type=mujoco.mjtGeom.mjGEOM_HFIELD,
            hfieldname="terrain",
            pos=[(xa + xb) / 2, (ya + yb) / 2, low],
            contype=0,
            conaffinity=1,
            condim=3,
            friction=[float(mu), 0.0, 0.0],
        )
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.joints = tuple(m.joint(i).name for i in range(m.njnt))
        self._qpos = np.array([m.jnt_qposadr[i] for i in range(m.njnt)])
        self._dof = np.array([m.jnt_dofadr[i] for i in range(m.njnt)])
        self._terrain = m.geom("terrain").id
        contact = {m.body(name).id for name in rig.contact_links}
        self._spheres = np.array(
            [g for g in range(m.ngeom) if m.geom_bodyid[g] in contact and g != self._terrain]
        )
        self._force = np.zeros(6)
        mujoco.mj_forward(m, self.data)

    def set_positions(self, q: dict[str, float]) -> None:
        for name, value in q.items():
            i = self.joints.index(name)
            self.data.qpos[self._qpos[i]] = value
            self.data.qvel[self._dof[i]] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.qpos[self._qpos].copy(), self.data.qvel[self._dof].copy()

    def step(self, forces: np.ndarray) -> None:
        """One time step with generalised forces ``forces`` (:attr:`joints` order)."""
        self.data.qfrc_applied[self._dof] = forces
        mujoco.mj_step(self.model, self.data)

    def link_pose(self, link: str) -> tuple[np.ndarray, np.ndarray]:
        body = self.model.body(link).id
        return self.data.xpos[body].copy(), self.data.xmat[body].reshape(3, 3).copy()

    def spheres(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.geom_xpos[self._spheres].copy(), self.model.geom_size[self._spheres, 0]

    def contacts(self) -> tuple[int, float]:
        count, total = 0, 0.0
        for i in range(self.data.ncon):
            contact = self.data.contact[i]
            if self._terrain in (contact.geom1, contact.geom2) and contact.dist <= 0:
                mujoco.mj_contactForce(self.model, self.data, i, self._force)
                count, total = count + 1, total + float(self._force[0])
        return count, total

    def save(self) -> mujoco.MjData:
        state = mujoco.MjData(self.model)
        mujoco.mj_copyData(state, self.model, self.data)
        return state

    def restore(self, state: mujoco.MjData) -> None:
        mujoco.mj_copyData(self.data, self.model, state)

    def close(self) -> None:
        pass
