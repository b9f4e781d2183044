"""The walk's robot in its world at the control rate (paper Sec. VI's simulation): PyBullet's
world with the terrain, the ray-cast map and ANYmal C (:meth:`WalkController._start`), the
250 Hz joint targets from the closed-form IK and the 2 ms physics steps
(:meth:`WalkController._simulate`, :meth:`WalkController._control`), the 50 Hz checks (falls,
support and slip events, :mod:`replicate.sim.causes`), the state log, and the loaded stances'
slip. :class:`replicate.sim.walk._Walker`, the step's state machine, runs on it.

Joint targets: stance feet in the planned base frame (so the legs move the base), the swing
foot in the measured one (so it tracks its path in the world);
:meth:`~replicate.sim.robot.Robot.apply_torques` turns them into torques every 2 ms physics step
(a joint impedance with a static feed-forward). A foot with less than its full load is held
between the measured and the planned frame in proportion to its load.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pybullet as pb
from numpy.typing import ArrayLike

from replicate.kinematics.model import LEGS, inverse_legs, standing_pose
from replicate.kinematics.workspace import workspace_margin
from replicate.sim import causes
from replicate.sim.mapping import ElevationMap, ElevationMapper
from replicate.sim.robot import SPAWN_HEIGHT, Robot
from replicate.sim.termination import fall_reason
from replicate.sim.tilt import TiltFeedback
from replicate.sim.walk_config import (
    CHECK_EVERY,
    CONTROL_EVERY,
    SETTLE_TIME,
    SHANK_HEIGHT,
    SOLVER_ITERATIONS,
    START_SCAN,
    SWING_FEEDBACK,
    SWING_LEAD_LIMIT,
    TIME_STEP,
    WalkConfig,
)
from replicate.sim.world import Heightfield, load_terrain

__all__ = ["Push", "WalkController", "base_rotation", "leg_joint_targets", "unwrap_rpy"]

#: An external force on the base [N, world frame] at a physics step's time [s], or None for none.
Push = Callable[[float], ArrayLike | None]


def leg_joint_targets(
    local: np.ndarray,
    planned: np.ndarray,
    swinging: int | None = None,
    path: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The legs' joint targets from their foot targets ``local (4, 3)`` (base frame, as the
    controller commands them), by the IK (:func:`~replicate.kinematics.model.inverse_legs`),
    with two fallbacks for a target out of reach (issue 37):

    1. the swing leg ``swinging`` (its target ``path (3,)`` without the feedback's lead): the
       lead must not push a reachable path out of reach;
    2. any leg still out of reach: its target in the planned base frame, ``planned (4, 3)``,
       where the plan kept it within reach (:func:`~replicate.sim.gait.reach_height`,
       :func:`~replicate.sim.gait.reachable_apex`). The measured frame, which a swing or a
       partly loaded foot follows, lags the planned one by the base's tracking error (2-5 cm
       measured at the IK failures of platform walks), which pushed those feet out of reach.

    Returns ``q (4, 3)`` (NaN where no target is reachable), ``ok (4,)`` and the targets used."""
    local = np.array(local, dtype=float)
    q, ok = inverse_legs(local)
    if swinging is not None and path is not None and not ok[swinging]:
        local[swinging] = path
        q_path, ok_path = inverse_legs(local)
        q[swinging], ok[swinging] = q_path[swinging], ok_path[swinging]
    if not ok.all():
        q_plan, ok_plan = inverse_legs(planned)
        rescue = ~ok & ok_plan
        q[rescue], ok[rescue] = q_plan[rescue], True
        local[rescue] = np.asarray(planned, dtype=float)[rescue]
    return q, ok, local


class WalkController:
    """The robot in its world, controlled at 250 Hz and checked at 50 Hz. A walk (its subclass
    :class:`~replicate.sim.walk._Walker`) sets ``config``, ``field`` and ``start``, then calls
    :meth:`_start`; it moves the plan (``base_pos``, ``base_rpy``, ``base_rotation``, ``targets``,
    ``load``, ``swinging``, ``landing``) and :meth:`_simulate` turns the plan into motion."""

    config: WalkConfig
    field: Heightfield
    start: np.ndarray
    push: Push | None = None  # run_walk's push, applied at every physics step

    def _start(self) -> None:
        """Connect PyBullet and build the world: the terrain, the ray-cast map with the start area
        mapped, the robot standing on its joint targets; then the control state."""
        config = self.config
        self.client = pb.connect(pb.GUI if config.gui else pb.DIRECT)
        pb.setGravity(0, 0, -9.81, physicsClientId=self.client)
        pb.setTimeStep(TIME_STEP, physicsClientId=self.client)
        pb.setPhysicsEngineParameter(
            numSolverIterations=SOLVER_ITERATIONS, physicsClientId=self.client
        )
        self.terrain = load_terrain(self.client, self.field)
        h = self.field.heights
        self.mapper = ElevationMapper(
            self.client,
            self.terrain,
            -1,
            (float(h.min()) - 0.5, float(h.max()) + 1.5),
            config.map_noise,
            config.map_dropout,
            np.random.default_rng([config.seed, 1]),
        )
        self.map = ElevationMap(self.mapper, self.field.extent)
        # The start area is mapped before the robot stands in it (as on the approach to it), so
        # the first patches are not blind where the robot's own body hides the ground.
        self.map.update((float(self.start[0]), float(self.start[1])), START_SCAN)
        ground = float(self.field.height_at(self.start[0], self.start[1]))
        self.robot = Robot(
            self.client,
            config.foot,
            [*self.start, ground + SPAWN_HEIGHT],
            friction=config.friction,
        )
        self.mapper.robot = self.robot.id
        self.q_cmd = np.array([standing_pose(leg) for leg in LEGS])
        self._swing_path: list[np.ndarray] = []  # the swing leg's last planned joint angles
        self.landing: set[int] = set()  # legs that touched down and are not yet loaded
        self.standing_com = self.robot.model_com(self.q_cmd)  # the model's, base frame
        self.robot.reset_joints(self.q_cmd)
        self.robot.command(self.q_cmd)
        # Time, logs and counters.
        self.t = 0.0
        self.ticks = 0  # physics steps
        self.control_ticks = 0  # control updates (the 50 Hz checks count these: a phase of an
        # odd number of physics steps would otherwise shift the checks off every physics step
        # a multiple of BODY_CHECK_EVERY, for the whole next phase)
        self.log: list[tuple] = []
        self.slips: list[dict] = []
        self.phase, self.swing_leg = "settle", ""
        self.stop: str | None = None
        self.ik_failures = 0
        self.touched = False  # the swing's touchdown force was felt
        self.swinging: int | None = None  # the leg in swing (its IK uses the measured base)
        # The plan: base pose, feet targets (world), each leg's load share and reference.
        self.state = self.robot.base_state()
        self.origin_x = float(self.state.position[0])
        self.base_pos = self.state.position.copy()
        self.base_rpy = np.zeros(3)
        self.base_rotation = np.eye(3)
        self.tilt = TiltFeedback()  # the base's roll/pitch PI
        self.targets = self.robot.foot_positions(self.state)
        self.load = np.ones(len(LEGS))
        self.slide = np.zeros((len(LEGS), 3))  # [m] each loaded stance's sliding so far
        self.anchors: list = [[] for _ in LEGS]  # the feet's contacts at the last check (Robot)
        self.stance_t = np.zeros(len(LEGS))  # [s] when it began (the foot fully loaded)
        self.stance_row = np.full(len(LEGS), -1)  # the footholds row it began at (-1: the start)
        self.loaded = np.zeros(len(LEGS), dtype=bool)  # in a loaded stance (slip is measured)
        self.events: list[causes.Event] = []  # what can make the walk fall or stall (causes)
        self._flagged: set[tuple[str, str]] = set()  # (cause, leg) already recorded this step
        self._support_min = math.inf  # the step's smallest centre-of-mass margin in its swing

    # ----------------------------------------------------------------------------- control
    def _stand(self) -> None:
        """Stand on the standing joint targets for the settling time, then take the plan (base
        pose, feet targets) and every foot's loaded stance from the measured state."""
        self.robot.feedforward(self.state, self.q_cmd, self.load)
        for _ in range(round(SETTLE_TIME / TIME_STEP)):
            self._physics_step()
        self.state = self.robot.base_state()
        self.origin_x = float(self.state.position[0])
        self.targets = self.robot.foot_positions(self.state)
        self.slide[:] = 0.0
        self.anchors = self.robot.contact_anchors(self.terrain)
        self.stance_t[:] = self.t
        self.loaded[:] = True
        self.base_pos = self.state.position.copy()
        self.base_rpy = unwrap_rpy(self.state.rpy, 0.0)
        self.base_rotation = base_rotation(self.base_rpy)

    def _physics_step(self) -> None:
        """One 2 ms physics step: the joint torques, the external push on the base if the walk
        has one (:func:`~replicate.sim.walk.run_walk`'s ``push``), PyBullet's step."""
        self.robot.apply_torques()
        if self.push is not None and (force := self.push(self.t)) is not None:
            force = np.asarray(force, dtype=float)
            if force.shape != (3,) or not np.all(np.isfinite(force)):
                raise ValueError(f"push({self.t:.3f}) must be 3 finite newtons, got {force!r}")
            position, _ = pb.getBasePositionAndOrientation(self.robot.id, self.client)
            pb.applyExternalForce(
                self.robot.id, -1, force.tolist(), position, pb.WORLD_FRAME, self.client
            )
        pb.stepSimulation(physicsClientId=self.client)
        self.t += TIME_STEP

    def _simulate(self, seconds: float, update) -> bool:
        """Advance ``seconds``; ``update(tau)`` (tau in [0, 1]) sets the plan at control ticks
        and may return True to end early. Returns whether it ended early."""
        n = max(1, round(seconds / TIME_STEP))
        log_every = max(1, round(self.config.log_period / TIME_STEP))
        for k in range(n):
            if k % CONTROL_EVERY == 0:
                if update is not None and update(k / n):
                    return True
                self._control()
                self.control_ticks += 1
                if self._check_fall():
                    return True
                if self.control_ticks % CHECK_EVERY == 0:
                    self._monitor()
            self._physics_step()
            self.ticks += 1
            if self.ticks % log_every == 0:
                self._log()
        return False

    def _control(self) -> None:
        """Joint targets: every foot's target in the planned base frame (a swing foot and a
        partly loaded one in the measured frame, in part) through the IK with its fallbacks
        (:func:`leg_joint_targets`; legs still out of reach keep their last target and are
        counted); the static feed-forward on the measured state with each leg's load share,
        and the swing leg's inertial one."""
        self.state = self.robot.base_state()
        feet = None
        if self.landing or self.swinging is not None:
            feet = self.robot.foot_positions(self.state)
        if self.landing:  # a landing foot yields vertically as its sole takes the load
            for j in self.landing:
                self.targets[j, 2] = min(self.targets[j, 2], feet[j, 2])
        planned = (self.targets - self.base_pos) @ self.tilt.corrected(
            self.base_rotation, self.state.rotation
        )
        local = planned.copy()
        measured = (self.targets - self.state.position) @ self.state.rotation
        path = None
        if self.swinging is not None:  # the swing foot tracks its path in the world
            k = self.swinging
            error = self.targets[k] - feet[k]
            error[2] = 0.0  # horizontal: the descent ends on contact, not at a height
            lead = SWING_FEEDBACK * error
            size = float(np.linalg.norm(lead))
            if size > SWING_LEAD_LIMIT:  # a foot held back by an obstacle is not pushed harder
                lead *= SWING_LEAD_LIMIT / size
            corrected = self.targets[k] + lead
            local[k] = (corrected - self.state.position) @ self.state.rotation
            path = measured[k]
        # A foot carrying less than its full load (touched down and not yet loaded, or being
        # unloaded before its swing) is held between the measured frame and the planned one in
        # proportion to its load: the frames differ by the base's tracking error (up to the
        # re-planning rule's 3 cm), which would otherwise jump the target of a foot that
        # carries no weight and slide it.
        partial = [j for j in range(len(LEGS)) if self.load[j] < 1.0 and j != self.swinging]
        if partial:
            w = self.load[partial, None]
            local[partial] = w * local[partial] + (1 - w) * measured[partial]
        q, ok, local = leg_joint_targets(local, planned, self.swinging, path)
        previous = self.q_cmd.copy()
        self.q_cmd[ok] = q[ok]
        self.ik_failures += int((~ok).sum())
        for j in np.flatnonzero(~ok):
            if ("reach", LEGS[j]) not in self._flagged:
                margin = float(workspace_margin(local[j][None], LEGS[j])[0])
                role = "swing" if j == self.swinging else f"stance, load {self.load[j]:.2f}"
                self._event(
                    "reach",
                    LEGS[j],
                    f"{LEGS[j]}'s target has no IK solution ({self.phase}, {role}, "
                    f"{margin * 100:+.1f} cm from the workspace border)",
                )
        dt = CONTROL_EVERY * TIME_STEP
        self.robot.command(self.q_cmd, (self.q_cmd - previous) / dt)
        qdd = np.zeros_like(self.q_cmd)
        if self.swinging is not None:
            qdd[self.swinging] = self._swing_acceleration(self.swinging, dt)
        self.robot.feedforward(self.state, self.robot.joint_positions(), self.load, qdd)

    def _swing_acceleration(self, k: int, dt: float) -> np.ndarray:
        """The swing leg's joint accelerations ``(3,)`` [rad/s^2] along its path, for the
        inertial feed-forward (:meth:`~replicate.sim.robot.Robot.feedforward`): the second
        difference of the IK of the target in the *planned* base frame (still during a swing),
        smooth where the measured frame's IK is not. Zero over a swing's first two ticks."""
        local = (self.targets[k] - self.base_pos) @ self.base_rotation
        q, ok = inverse_legs(np.repeat(local[None], 4, axis=0))
        if not ok[k]:
            self._swing_path = []
            return np.zeros(3)
        self._swing_path = [*self._swing_path[-2:], q[k]]
        if len(self._swing_path) < 3:
            return np.zeros(3)
        before, now, after = self._swing_path
        return (after - 2 * now + before) / dt**2

    def _check_fall(self) -> bool:
        """Whether the walk has stopped: :func:`~replicate.sim.termination.fall_reason` of the
        measured base (the terrain and the bodies checked at 50 Hz) sets the stop."""
        reason = fall_reason(
            self.state.position,
            self.state.rpy,
            self.control_ticks % CHECK_EVERY == 0,
            self.field.height_at,
            lambda: self.robot.body_contact(self.terrain),
        )
        if reason is not None:
            self.stop = reason
            if reason == "fell: body on the ground":
                self._event("collision", "body", "the body or a thigh touched the ground")
        return self.stop is not None

    def _event(self, cause: str, leg: str, detail: str) -> None:
        """Record a :class:`~replicate.sim.causes.Event`, once per cause and leg per step."""
        if (cause, leg) not in self._flagged:
            self._flagged.add((cause, leg))
            self.events.append(causes.Event(self.t, cause, detail))

    def _monitor(self) -> None:
        """The support and slip events (:mod:`~replicate.sim.causes`), at 50 Hz: in a swing, the
        centre of mass's margin inside the stance soles' triangle; every loaded foot's slide."""
        if self.phase == "swing" and self.swinging is not None:
            stance = [j for j in range(len(LEGS)) if j != self.swinging]
            soles = self.robot.sole_points()
            com = self.robot.centre_of_mass()[:2]
            margin = causes.triangle_margin(com, soles[stance, :2])
            self._support_min = min(self._support_min, margin)
            if margin < causes.SUPPORT_LIMIT:
                self._event(
                    "support",
                    LEGS[self.swinging],
                    f"centre of mass {margin * 100:.1f} cm inside the stance triangle",
                )
        self._measure_slide()
        slide = np.linalg.norm(self.slide, axis=1)
        for j in np.flatnonzero(self.loaded & (slide > causes.SLIP_LIMIT)):
            self._event("slip", LEGS[j], f"{LEGS[j]} slid {slide[j] * 100:.1f} cm loaded")

    def _log(self) -> None:
        s = self.robot.base_state()
        self.log.append(
            (
                self.t,
                *s.position,
                *s.rpy,
                float(s.position[0] - self.origin_x),
                self.phase,
                self.swing_leg,
            )
        )

    def _measure_slide(self) -> None:
        """Add each loaded foot's sliding since the last check (the travel of its contacts'
        material points along the terrain, :meth:`~replicate.sim.robot.Robot.anchor_slide`) to
        its stance's, and anchor the contacts anew."""
        step = self.robot.anchor_slide(self.anchors)
        self.slide[self.loaded] += step[self.loaded]
        self.anchors = self.robot.contact_anchors(self.terrain)

    def _end_stance(self, k: int) -> None:
        """A loaded stance ends (its foot begins to unload): how far the foot slid along the
        terrain since it carried its full load (:meth:`_measure_slide`, summed at 50 Hz: the
        contacts' material points, so a ball rolling or a sole rocking over the stance is not a
        slip) is its slip; the loading before and the unloading after are not in it."""
        self._measure_slide()
        slip = float(np.linalg.norm(self.slide[k]))
        self.slips.append(
            {
                "t": self.t,
                "leg": LEGS[k],
                "slip_m": slip,
                "duration_s": self.t - float(self.stance_t[k]),
                "row": int(self.stance_row[k]),
            }
        )
        self.loaded[k] = False

    def _touchdown(self, k: int) -> tuple[np.ndarray, bool]:
        """The foot holds where it touched down (its target; its stance begins once it carries
        its load, :meth:`~replicate.sim.walk._Walker._settled`)."""
        self.targets[k] = self.robot.foot_positions(self.robot.base_state())[k]
        self.landing.add(k)
        touchdown = self.robot.sole_points()[k]
        contact = self.touched or self.robot.leg_force(self.terrain, LEGS[k]) > 1.0
        self._sole_contacts = self._contact_points(k)
        return touchdown, contact

    def _contact_points(self, k: int) -> int:
        """PyBullet's contact points between leg ``k``'s foot links and the terrain."""
        links = self.robot.contact_links[LEGS[k]]
        return sum(c[3] in links for c in self.robot.leg_contacts(self.terrain, LEGS[k]))

    def _swing_collision(self, leg: str, target: np.ndarray, before_descent: bool) -> bool:
        """Whether the swing leg touches the terrain where it should not: anywhere before the
        descent, or with its shank (a contact more than :data:`SHANK_HEIGHT` above the FOOT
        frame) at any time."""
        contacts = self.robot.leg_contacts(self.terrain, leg)
        if before_descent:
            return bool(contacts)
        foot_z = self.robot.foot_positions(self.state)[LEGS.index(leg), 2]
        return any(c[5][2] > foot_z + SHANK_HEIGHT for c in contacts)


def base_rotation(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrix of roll, pitch, yaw (PyBullet's convention)."""
    quaternion = pb.getQuaternionFromEuler([float(v) for v in rpy])
    return np.array(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)


def unwrap_rpy(rpy: np.ndarray, heading: float) -> np.ndarray:
    """``rpy`` with the yaw taken within pi of ``heading`` (so the turn back is the short one)."""
    out = np.array(rpy, dtype=float)
    out[2] = heading + (out[2] - heading + math.pi) % (2 * math.pi) - math.pi
    return out
