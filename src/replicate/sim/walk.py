"""One walk: ANYmal C crosses a terrain with a foot and a foothold planner (paper Sec. VI).

:func:`run_walk` builds the world (:mod:`.world`), maps the start area before the robot stands
in it, loads the robot with its feet (:mod:`.robot`, :mod:`.feet`), and runs the statically
stable crawl of :mod:`.gait` with the planner in the loop at every step on the ray-cast map of
:mod:`.mapping`. A step is five phases (:class:`_Walker`):

1. *shift*: the swing leg's nominal foothold is one step beyond its previous nominal, shortened
   until it lies >= 5 cm inside the leg's workspace; the base moves to free_gait's geometric pose
   on the stance (over the support triangle of the three stance feet shrunk by 0.04 m, at the
   feet's mean height + the nominal height, lowered or raised until every stance foot is >= 2 cm
   inside its workspace, :func:`~replicate.sim.gait.reach_height`, oriented by
   :func:`~replicate.sim.gait.stance_orientation`) while the swing leg's load fades out;
2. *plan*: the hip-centred 40 x 40 patch is scanned and the planner picks the foothold;
3. *swing*: the foot follows a spline 0.08 m above the highest mapped terrain under its path
   (lower where the leg could not reach that high, :func:`~replicate.sim.gait.reachable_apex`),
   its sole aimed by where it will lie level under its ankle, with the swing's inertial
   feed-forward and a task-space lead on its horizontal error, and is lowered until it touches
   (contacts before the descent are swing collisions);
4. *touchdown*: the foot holds where it touched, yielding vertically while its sole takes the
   load; its loaded stance begins once it carries its full load and ends when its unloading
   begins (its slip is the sliding in between);
5. *record*: the step's row (nominal, its offset from the hip and workspace margin, planned and
   touchdown footholds, the planner's cost, the patch's missing cells, the plan's timing:
   ``map_ms`` for the ray casts and the patch, ``planning_ms`` for the planner's ``plan``,
   ``network_ms`` for the CNN's network within it, the rest of it eq. 9's cost on the class
   index and eq. 1's selection).

Joint targets come from :mod:`replicate.kinematics`' closed-form IK at 250 Hz: stance feet in the
planned base frame (so the legs move the base), the swing foot in the measured one (so it
tracks its path in the world); :meth:`~replicate.sim.robot.Robot.apply_torques` turns them into
torques every 2 ms physics step (a joint impedance with a static feed-forward). The plan is kept
from step to step; it restarts from the measured pose only when the base is 3 cm or 3 deg off it
(``replans``). A run ends when the robot has travelled ``distance``, falls (|roll| or |pitch| >
35 deg, the base within 0.25 m of the ground, a body or thigh on the ground, or a non-finite
state), gets stuck (less than 2 cm of progress over 8 steps; the reason names swing collisions
when half of those swings had one) or runs out of time; a fall or a stall names its cause from
the events of the steps before it (:mod:`replicate.sim.causes`: reach, support, slip, collision,
other). A foot with less than its full load is held between the measured and the planned frame
in proportion to its load.

Bad input is refused before the walk with a ``ValueError`` saying what is wrong: a
:class:`WalkConfig` field out of range, a terrain that cuts into the robot's spawn pose
(:func:`check_spawn`); during the walk, a planner's invalid :class:`~replicate.planner.
FootholdChoice` (:func:`check_choice`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb
from scipy.ndimage import maximum_filter

from replicate.cost import ALPHA_D, NoFeasibleFoothold
from replicate.foot import get_foot
from replicate.kinematics.model import LEGS, inverse_legs, standing_pose
from replicate.kinematics.workspace import workspace_margin
from replicate.maps import position_cell, position_cells
from replicate.planner import BaselinePlanner, CnnPlanner, OraclePlanner
from replicate.sim import causes, gait
from replicate.sim.feet import CONTACT_OFFSET
from replicate.sim.mapping import ElevationMap, ElevationMapper, Patch
from replicate.sim.robot import SPAWN_HEIGHT, Robot
from replicate.sim.termination import fall_reason, stall_cause, stall_reason
from replicate.sim.tilt import TiltFeedback
from replicate.sim.walk_checks import check_choice, check_spawn, spawn_feet, standing_feet
from replicate.sim.walk_config import (
    BODY_CHECK_EVERY,
    CHECK_EVERY,
    CONTROL_EVERY,
    DESCENT,
    FALL_HEIGHT,
    FALL_TILT,
    LIFTED,
    LOAD_RAMP,
    MIN_SHIFT,
    PLAN_SCAN,
    PLANNERS,
    REPLAN_DISTANCE,
    REPLAN_TILT,
    SETTLE_TIME,
    SHANK_HEIGHT,
    SIMULATION_VERSION,
    SLIP_COLUMNS,
    SOLVER_ITERATIONS,
    START_SCAN,
    STUCK_PROGRESS,
    STUCK_STEPS,
    SWING_FEEDBACK,
    SWING_LEAD_LIMIT,
    TILT_GAIN,
    TILT_INTEGRAL_GAIN,
    TILT_INTEGRAL_LIMIT,
    TILT_LIMIT,
    TIME_STEP,
    TOUCHDOWN_FORCE,
    WalkConfig,
)
from replicate.sim.walk_result import WalkRecord, WalkResult, build_result
from replicate.sim.world import as_heightfield, load_terrain

__all__ = [
    "BODY_CHECK_EVERY",
    "CHECK_EVERY",
    "CONTROL_EVERY",
    "DESCENT",
    "FALL_HEIGHT",
    "FALL_TILT",
    "LIFTED",
    "LOAD_RAMP",
    "MIN_SHIFT",
    "PLANNERS",
    "PLAN_SCAN",
    "REPLAN_DISTANCE",
    "REPLAN_TILT",
    "SETTLE_TIME",
    "SHANK_HEIGHT",
    "SIMULATION_VERSION",
    "SLIP_COLUMNS",
    "SOLVER_ITERATIONS",
    "START_SCAN",
    "STUCK_PROGRESS",
    "STUCK_STEPS",
    "SWING_FEEDBACK",
    "SWING_LEAD_LIMIT",
    "TILT_GAIN",
    "TILT_INTEGRAL_GAIN",
    "TILT_INTEGRAL_LIMIT",
    "TILT_LIMIT",
    "TIME_STEP",
    "TOUCHDOWN_FORCE",
    "StepPlan",
    "WalkConfig",
    "WalkResult",
    "check_choice",
    "check_spawn",
    "make_planner",
    "run_walk",
    "spawn_feet",
    "stall_cause",
    "stall_reason",
    "standing_feet",
]


def make_planner(name: str, checkpoint: str | Path | None, alpha_d: float = ALPHA_D):
    """A planner by name; the oracle uses the checkpoint's dataset calibration when given.
    ``alpha_d`` [classes per metre] weighs eq. 2's distance term of the CNN and the oracle (the
    baseline's spiral search has no such term). The CNN planner is the package's default,
    ONNX Runtime (:meth:`~replicate.planner.CnnPlanner.from_checkpoint`)."""
    if name == "cnn":
        return CnnPlanner.from_checkpoint(checkpoint, alpha_d=alpha_d)
    if name == "oracle":
        if checkpoint:
            return OraclePlanner.from_checkpoint(checkpoint, alpha_d=alpha_d)
        return OraclePlanner(alpha_d=alpha_d)
    return BaselinePlanner()


@dataclass(frozen=True)
class StepPlan:
    """What a step's plan decided (:meth:`_Walker._plan`): the planner's choice, the foothold in
    the world [m] (the patch's median height under a fallback on a missing cell), the hip it was
    planned from [m], its cost (the exact oracle's eq. 1 total at the chosen cell, on the
    planner's map), the patch and its share of unmapped cells, and the plan's timing [ms]:
    ``map_ms``, ``planning_ms``, ``network_ms``."""

    choice: Any
    foothold: np.ndarray
    hip: np.ndarray
    cost: float
    patch: Patch
    patch_missing: float
    timing: dict[str, float]


class _Walker:
    """The walk's state machine (one instance per run): a step is the phases :meth:`_shift`,
    :meth:`_plan`, :meth:`_swing`, :meth:`_touchdown` and :meth:`_record`."""

    def __init__(self, config: WalkConfig) -> None:
        self.config = config
        self.rng = np.random.default_rng(config.seed)
        self.field = as_heightfield(config.terrain, config.resolution, config.terrain_seed)
        jitter = config.start_jitter
        self.start = self.rng.uniform(-jitter, jitter, 2) if jitter > 0 else np.zeros(2)
        check_spawn(self.field, self.start)  # before PyBullet: bad input leaves nothing behind
        planner = config.planner
        self.planner = (
            make_planner(planner, config.checkpoint, config.alpha_d)
            if isinstance(planner, str)
            else planner
        )
        # The per-step measures' yardstick, one exact oracle for every planner (steps.py).
        self.yardstick = (
            self.planner
            if isinstance(self.planner, OraclePlanner)
            else make_planner("oracle", config.checkpoint, config.alpha_d)
        )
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
        self.foot_shape = get_foot(config.foot)
        self.nominal_stance = standing_feet()
        self.direction = np.array([1.0, 0.0])  # the walk goes along +x
        # Time, logs and counters.
        self.t = 0.0
        self.ticks = 0  # physics steps
        self.control_ticks = 0  # control updates (the 50 Hz checks count these: a phase of an
        # odd number of physics steps would otherwise shift the checks off every physics step
        # a multiple of BODY_CHECK_EVERY, for the whole next phase)
        self.log: list[tuple] = []
        self.footholds: list[dict] = []
        self.slips: list[dict] = []
        self.planning_ms: list[float] = []
        self.phase, self.swing_leg = "settle", ""
        self.stop: str | None = None
        self.ik_failures = 0
        self.replans = 0
        self.swing_collisions = 0
        self.collided = [False] * STUCK_STEPS  # the latest steps' swings, for stop_reason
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
        self.stances: list[dict] = []  # the controller's stance of each shift (steps.py)
        self.events: list[causes.Event] = []  # what can make the walk fall or stall (causes)
        self.step_starts: list[float] = []  # [s] when each step began
        self._flagged: set[tuple[str, str]] = set()  # (cause, leg) already recorded this step
        self._support_min = math.inf  # the step's smallest centre-of-mass margin in its swing
        self._reach_margin = math.nan  # the stance feet's smallest workspace margin at the shift
        self.nominals = {leg: self.targets[k, :2].copy() for k, leg in enumerate(LEGS)}
        self.nominal_height = float(SPAWN_HEIGHT)
        self.com_offset = np.zeros(2)
        self.shift_time = max(
            MIN_SHIFT, config.step_length / (4 * config.speed) - config.swing_duration
        )

    # ----------------------------------------------------------------------------- stepping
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
            self.robot.apply_torques()
            pb.stepSimulation(physicsClientId=self.client)
            self.t += TIME_STEP
            self.ticks += 1
            if self.ticks % log_every == 0:
                self._log()
        return False

    def _control(self) -> None:
        """Joint targets: every foot's target in the planned base frame through the IK (failed
        legs keep their last target and are counted); the static feed-forward on the measured
        state with each leg's load share, and the swing leg's inertial one."""
        self.state = self.robot.base_state()
        feet = None
        if self.landing or self.swinging is not None:
            feet = self.robot.foot_positions(self.state)
        if self.landing:  # a landing foot yields vertically as its sole takes the load
            for j in self.landing:
                self.targets[j, 2] = min(self.targets[j, 2], feet[j, 2])
        local = (self.targets - self.base_pos) @ self.tilt.corrected(
            self.base_rotation, self.state.rotation
        )
        measured = (self.targets - self.state.position) @ self.state.rotation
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
        # A foot carrying less than its full load (touched down and not yet loaded, or being
        # unloaded before its swing) is held between the measured frame and the planned one in
        # proportion to its load: the frames differ by the base's tracking error (up to the
        # re-planning rule's 3 cm), which would otherwise jump the target of a foot that
        # carries no weight and slide it.
        partial = [j for j in range(len(LEGS)) if self.load[j] < 1.0 and j != self.swinging]
        if partial:
            w = self.load[partial, None]
            local[partial] = w * local[partial] + (1 - w) * measured[partial]
        q, ok = inverse_legs(local)
        if self.swinging is not None and not ok[self.swinging]:
            # The feedback's lead must not push a reachable path out of reach: the path itself.
            k = self.swinging
            local[k] = measured[k]
            q_path, ok_path = inverse_legs(local)
            q[k], ok[k] = q_path[k], ok_path[k]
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

    # ----------------------------------------------------------------------------- the walk
    def run(self) -> WalkResult:
        wall = time.perf_counter()
        cfg = self.config
        self._settle()
        start_feet = {leg: self.targets[k].copy() for k, leg in enumerate(LEGS)}
        first = gait.nominal_footholds(start_feet, self.direction, cfg.step_length, 1)
        lengths = gait.first_step_lengths(start_feet, first)
        n_max = math.ceil(cfg.distance / cfg.step_length * 4) + 8
        progress: list[float] = []
        for step, leg in enumerate(gait.leg_sequence(lengths, n_max)):
            if self.stop or not self._step(step, leg):
                break
            progress.append(float(self.state.position[0] - self.origin_x))
            if progress[-1] >= cfg.distance:
                self.stop = "distance reached"
                break
            stall = stall_reason(progress, self.collided)
            if stall:
                self.stop = stall
                break
            if self.t > cfg.time_limit:
                self.stop = "stuck: out of time"
                break
        else:
            self.stop = self.stop or "out of steps"
        return self._result(time.perf_counter() - wall)

    def _settle(self) -> None:
        """Stand on the standing joint targets, then take the plan from the measured state."""
        self.robot.feedforward(self.state, self.q_cmd, self.load)
        for _ in range(round(SETTLE_TIME / TIME_STEP)):
            self.robot.apply_torques()
            pb.stepSimulation(physicsClientId=self.client)
            self.t += TIME_STEP
        self.state = self.robot.base_state()
        self.origin_x = float(self.state.position[0])
        self.targets = self.robot.foot_positions(self.state)
        self.slide[:] = 0.0
        self.anchors = self.robot.contact_anchors(self.terrain)
        self.stance_t[:] = self.t
        self.loaded[:] = True
        self.nominals = {leg: self.targets[k, :2].copy() for k, leg in enumerate(LEGS)}
        self.base_pos = self.state.position.copy()
        self.base_rpy = _unwrap_rpy(self.state.rpy, 0.0)
        self.base_rotation = _rotation(self.base_rpy)
        com = self.robot.centre_of_mass()
        self.com_offset = ((com - self.state.position) @ self.base_rotation)[:2]
        self.nominal_height = float(self.base_pos[2] - self.targets[:, 2].mean())

    def _step(self, step: int, leg: str) -> bool:
        k = LEGS.index(leg)
        self.step_starts.append(self.t)
        self._flagged.clear()
        self._support_min = math.inf
        self._replan_if_off()
        nominal, fraction, margin = self._nominal(leg)
        if not self._shift(k, nominal):
            return False
        plan = self._plan(k, nominal)
        if plan is None:
            return False
        collided = self._swing(k, plan)
        if self.stop:
            return False
        touchdown, contact = self._touchdown(k)
        self._record(step, leg, nominal, fraction, margin, plan, touchdown, contact)
        self.collided = [*self.collided[1:], collided]
        self.swing_collisions += int(collided)
        self.footholds[-1]["swing_collision"] = collided
        support = self._support_min if math.isfinite(self._support_min) else math.nan
        self.footholds[-1]["reach_margin_m"] = self._reach_margin  # the stance's, at the shift
        self.footholds[-1]["support_margin_m"] = support  # NaN: the swing had no 50 Hz check
        return True

    def _replan_if_off(self) -> None:
        """The re-planning rule: the base plan continues from the last plan, unless the measured
        base is more than :data:`REPLAN_DISTANCE` or :data:`REPLAN_TILT` off it (a slip, a push);
        then the plan restarts from the measured pose (counted in ``replans``)."""
        state = self.robot.base_state()
        self.state = state
        measured = _unwrap_rpy(state.rpy, self.base_rpy[2])
        off_distance = float(np.linalg.norm(state.position - self.base_pos))
        off_tilt = float(np.abs(measured[:2] - self.base_rpy[:2]).max())
        if off_distance > REPLAN_DISTANCE or off_tilt > REPLAN_TILT:
            self.replans += 1
            self.base_pos = state.position.copy()
            self.base_rpy = measured
            self.base_rotation = _rotation(measured)

    def _nominal(self, leg: str) -> tuple[np.ndarray, float, float]:
        """The leg's next nominal foothold on the reference (one step beyond its previous
        nominal), shortened until it lies >= 5 cm inside the leg's workspace from where the base
        will stand (:func:`~replicate.sim.gait.shortened_nominal`)."""
        cfg, k = self.config, LEGS.index(leg)
        stance = [j for j in range(4) if j != k]
        desired = (
            self.targets[stance, :2].sum(axis=0)
            + self.nominals[leg]
            + cfg.step_length * self.direction
        ) / 4
        base_xy = gait.support_target(self.targets[stance, :2], desired, self.com_offset)
        base = np.array([base_xy[0], base_xy[1], self.base_pos[2]])
        ground = self.targets[k, 2]

        def margin(xy: np.ndarray) -> np.ndarray:
            heights = self.map.heights_near(xy)
            z = np.where(np.isfinite(heights), heights + CONTACT_OFFSET, ground)
            points = np.column_stack([xy, z]) - base
            return workspace_margin(points @ self.base_rotation, leg)

        xy, fraction, m = gait.shortened_nominal(
            self.nominals[leg], self.direction, cfg.step_length, margin
        )
        self.nominals[leg] = xy
        return xy, fraction, m

    def _shift(self, k: int, nominal: np.ndarray) -> bool:
        """Move the base to free_gait's geometric pose on the stance (position over the support
        triangle of the three stance feet shrunk by 0.04 m, height the feet's mean plus the
        nominal height, orientation :func:`~replicate.sim.gait.stance_orientation`) while the
        swing leg's load fades out."""
        cfg = self.config
        stance = [j for j in range(4) if j != k]
        desired = (self.targets[stance, :2].sum(axis=0) + nominal) / 4
        goal_xy = gait.support_target(
            self.targets[stance, :2], desired, self._landing_com_offset(k, nominal)
        )
        goal_rpy = gait.stance_orientation(self.targets, self.nominal_stance)
        goal_rpy = _unwrap_rpy(goal_rpy, self.base_rpy[2])
        goal_z = float(self.targets[:, 2].mean()) + self.nominal_height
        start_pos, start_rpy = self.base_pos.copy(), self.base_rpy.copy()
        goal, self._reach_margin = gait.reach_height(
            np.array([goal_xy[0], goal_xy[1], goal_z]),
            _rotation(goal_rpy),
            self.targets[stance],
            [LEGS[j] for j in stance],
        )
        self.phase, self.swing_leg = "shift", LEGS[k]
        arriving = [j for j in range(4) if self.load[j] < 1.0 and j != k]
        # The stance the controller now uses: its feet (the targets) and the pose it aims at.
        self.stances.append(
            {
                "after_row": len(self.footholds) - 1,
                "leg": LEGS[k],
                "t_start": self.t,
                "t_end": math.nan,
                "roll": float(goal_rpy[0]),
                "pitch": float(goal_rpy[1]),
            }
        )

        def shift(tau: float) -> bool:
            blend = gait.smoothstep(tau)
            self.base_pos = start_pos + (goal - start_pos) * blend
            self.base_rpy = start_rpy + (goal_rpy - start_rpy) * blend
            self.base_rotation = _rotation(self.base_rpy)
            for j in list(arriving):
                self.load[j] = min(1.0, tau / LOAD_RAMP)
                if self.load[j] >= 1.0:
                    self._settled(j)
                    arriving.remove(j)
            unloading = min(1.0, (1.0 - tau) / LOAD_RAMP)
            if unloading < 1.0 and self.loaded[k]:  # its loaded stance ends as unloading begins
                self._end_stance(k)
            self.load[k] = unloading
            return False

        distance = float(np.linalg.norm(goal - start_pos))
        if self._simulate(max(self.shift_time, distance / (2 * cfg.speed)), shift):
            return False
        self.base_pos, self.base_rpy = goal, goal_rpy
        self.base_rotation = _rotation(goal_rpy)
        self.stances[-1]["t_end"] = self.t
        if self.loaded[k]:
            self._end_stance(k)
        self.load[k] = 0.0
        for j in arriving:
            self.load[j] = 1.0
            self._settled(j)
        return True

    def _landing_com_offset(self, k: int, nominal: np.ndarray) -> np.ndarray:
        """The centre of mass's horizontal offset from the base (base frame) once the swing
        leg has reached its nominal foothold: the swing carries the leg's mass forward, so this
        is the support triangle's binding case. The measured standing offset plus the model's
        change from the standing pose."""
        q = self.q_cmd.copy()
        land = np.append(nominal, self.targets[k, 2]) - self.base_pos
        q_land, ok = inverse_legs(np.repeat((land @ self.base_rotation)[None], 4, axis=0))
        if ok[k]:
            q[k] = q_land[k]
        change = self.robot.model_com(q) - self.standing_com
        return self.com_offset + change[:2]

    def _settled(self, k: int) -> None:
        """A foot that touched down carries its full load: its stance begins where it now stands
        (a soft sole lands on its curved tips and rolls flat as it is loaded, the FOOT frame
        moving a few millimetres; that is not a slip), and its target follows."""
        self.landing.discard(k)
        self.targets[k] = self.robot.foot_positions(self.robot.base_state())[k]
        self.slide[k] = 0.0
        self.anchors[k] = self.robot.contact_anchors(self.terrain)[k]
        self.stance_t[k], self.loaded[k] = self.t, True
        rows = [r for r, row in enumerate(self.footholds) if row["leg"] == LEGS[k]]
        self.stance_row[k] = rows[-1] if rows else -1
        if rows:  # where the foot came to stand
            x, y, z = self.robot.sole_points()[k]
            self.footholds[rows[-1]].update(
                touchdown_x=x, touchdown_y=y, touchdown_z=z, sole_contacts=self._contact_points(k)
            )

    def _plan(self, k: int, nominal: np.ndarray) -> StepPlan | None:
        """Map the swing leg's hip-centred patch (the hip where the base now stands, as the foot
        will land), then let the planner choose on it; None when the nominal left the map (the
        walk stops, stuck)."""
        self.phase = "plan"
        self.state = self.robot.base_state()
        hip = self.robot.hip_positions(self.state)[k]
        t0 = time.perf_counter()
        self.map.update((hip[0], hip[1]), PLAN_SCAN)
        patch = self.map.patch((hip[0], hip[1]))
        map_ms = (time.perf_counter() - t0) * 1e3
        elevation = patch.heights - hip[2]
        try:
            cell = position_cell(tuple(nominal - hip[:2]), elevation.shape, patch.resolution)
        except ValueError:
            # The feet held back (by an obstacle) while the nominals went on: a stall too.
            self.stop = f"stuck: nominal foothold outside the map ({stall_cause(self.collided)})"
            return None
        t0 = time.perf_counter()
        try:
            choice = self.planner.plan(elevation, cell, self.foot_shape, LEGS[k])
        except NoFeasibleFoothold as err:  # no cell feasible: the nominal, as the walk goes on
            if err.fallback is None:
                raise
            choice = err.fallback
        self.planning_ms.append((time.perf_counter() - t0) * 1e3)
        # The step's parts [ms]: ray casts and patch, the whole plan, its network (CNN only).
        network_ms = getattr(self.planner, "network_ms", None)
        timing = {
            "map_ms": map_ms,
            "planning_ms": self.planning_ms[-1],
            "network_ms": math.nan if network_ms is None else network_ms,
        }
        check_choice(choice, elevation, patch.resolution, self.planner)
        if self.yardstick is self.planner:
            cost = choice.cost
        else:  # the exact oracle's eq. 1 total at the planned cell, on the map planned on
            total = self.yardstick.total_map(elevation, cell, self.foot_shape, LEGS[k])
            cost = float(total[choice.index])
        x, y = hip[0] + choice.position[0], hip[1] + choice.position[1]
        z = hip[2] + choice.position[2]
        if not np.isfinite(z):  # the nominal fallback on a missing cell: the patch's median
            z = float(np.nanmedian(patch.heights)) if np.isfinite(patch.heights).any() else 0.0
        missing = float(np.isnan(patch.heights).mean())
        return StepPlan(choice, np.array([x, y, z]), hip.copy(), cost, patch, missing, timing)

    def _swing(self, k: int, plan: StepPlan) -> bool:
        """Lift the foot from where it stands (ending its stance: its drift is a slip) along the
        spline to the planned foothold, over the highest terrain of the plan's patch under its
        path; returns whether it touched the terrain before its descent (or with its shank at
        any time): a swing collision."""
        cfg, leg, foothold = self.config, LEGS[k], plan.foothold
        self.phase = "swing"
        lift = self.robot.foot_positions(self.robot.base_state())[k]
        land = foothold + np.array([0.0, 0.0, CONTACT_OFFSET])
        highest = _terrain_max(plan.patch, lift, land)
        apex = gait.swing_apex(lift, land, highest, cfg.clearance)
        apex = gait.reachable_apex(
            lift, land, apex, highest, self.robot.base_state(), LEGS[k], cfg.clearance
        )
        self.touched = False
        collided, aimed = False, False

        def swing(tau: float) -> bool:
            nonlocal collided, aimed, land
            if tau >= LIFTED and not aimed:  # aim the sole, hanging free now, at the foothold
                base = self.robot.base_state()
                sole = self.robot.foot_positions(base)[k] - self.robot.level_sole_points(base)[k]
                land = foothold + np.array([sole[0], sole[1], CONTACT_OFFSET])
                aimed = True
            self.targets[k] = gait.swing_point(lift, land, apex, tau)
            if tau > LIFTED and not collided:
                collided = self._swing_collision(leg, self.targets[k], tau < DESCENT)
                if collided:
                    self._event("collision", leg, f"{leg}'s swing touched the terrain")
            if tau > DESCENT and self.robot.leg_force(self.terrain, leg) > TOUCHDOWN_FORCE:
                self.touched = True
                return True
            return False

        self.swinging, self._swing_path = k, []
        ended = self._simulate(cfg.swing_duration, swing)
        if self.stop or ended:
            self.swinging = None
            return collided
        lowest = land - np.array([0.0, 0.0, 0.05])  # lower up to 5 cm below the plan

        def lower(tau: float) -> bool:
            self.targets[k] = land + (lowest - land) * tau
            if self.robot.leg_force(self.terrain, leg) > TOUCHDOWN_FORCE:
                self.touched = True
                return True
            return False

        self._simulate(0.5, lower)
        self.swinging = None
        return collided

    def _swing_collision(self, leg: str, target: np.ndarray, before_descent: bool) -> bool:
        """Whether the swing leg touches the terrain where it should not: anywhere before the
        descent, or with its shank (a contact more than :data:`SHANK_HEIGHT` above the FOOT
        frame) at any time."""
        contacts = self.robot.leg_contacts(self.terrain, leg)
        if before_descent:
            return bool(contacts)
        foot_z = self.robot.foot_positions(self.state)[LEGS.index(leg), 2]
        return any(c[5][2] > foot_z + SHANK_HEIGHT for c in contacts)

    def _touchdown(self, k: int) -> tuple[np.ndarray, bool]:
        """The foot holds where it touched down (its target; its stance begins once it carries
        its load, :meth:`_settled`)."""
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

    def _record(self, step, leg, nominal, fraction, margin, plan: StepPlan, touchdown, contact):
        hip = self.robot.hip_positions(self.state)[LEGS.index(leg)]
        offset = (np.append(nominal, hip[2]) - hip) @ self.base_rotation
        self.footholds.append(
            {
                "step": step,
                "leg": leg,
                "nominal_x": nominal[0],
                "nominal_y": nominal[1],
                "nominal_dx_hip": offset[0],
                "nominal_dy_hip": offset[1],
                "nominal_step_fraction": fraction,
                "nominal_margin_m": margin,
                "planned_x": plan.foothold[0],
                "planned_y": plan.foothold[1],
                "planned_z": plan.foothold[2],
                "touchdown_x": touchdown[0],
                "touchdown_y": touchdown[1],
                "touchdown_z": touchdown[2],
                "first_contact_x": touchdown[0],
                "first_contact_y": touchdown[1],
                "first_contact_z": touchdown[2],
                "plan_hip_x": plan.hip[0],
                "plan_hip_y": plan.hip[1],
                "plan_hip_z": plan.hip[2],
                "sole_contacts": self._sole_contacts,
                "cost": plan.cost,
                "planner_cost": plan.choice.cost,
                "feasible": plan.choice.feasible,
                "patch_missing": plan.patch_missing,
                "contact": contact,
                "t": self.t,
                **plan.timing,
            }
        )

    def _result(self, wall: float) -> WalkResult:
        """The walk's :class:`WalkResult` from what it recorded (:func:`build_result`)."""
        tracking = self.robot.tracking
        pb.disconnect(self.client)
        return build_result(
            self.config,
            WalkRecord(self.log, self.footholds, self.slips, self.stances, self.events),
            stop=self.stop or "ended",
            step_starts=self.step_starts,
            sim_time=self.t,
            wall_time=wall,
            planning_ms=self.planning_ms,
            field=self.field,
            yardstick=self.yardstick,
            foot_shape=self.foot_shape,
            counts=(self.swing_collisions, self.ik_failures, self.replans),
            tracking=(math.degrees(tracking.rms), math.degrees(tracking.max_abs)),
        )


def _rotation(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrix of roll, pitch, yaw (PyBullet's convention)."""
    quaternion = pb.getQuaternionFromEuler([float(v) for v in rpy])
    return np.array(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)


def _unwrap_rpy(rpy: np.ndarray, heading: float) -> np.ndarray:
    """``rpy`` with the yaw taken within pi of ``heading`` (so the turn back is the short one)."""
    out = np.array(rpy, dtype=float)
    out[2] = heading + (out[2] - heading + math.pi) % (2 * math.pi) - math.pi
    return out


def _terrain_max(patch: Patch, start: np.ndarray, end: np.ndarray) -> float:
    """Highest mapped terrain within 5 cm of the straight swing path (NaN cells ignored)."""
    s = np.linspace(0.0, 1.0, 25)[:, None]
    xy = start[:2] + (end[:2] - start[:2]) * s - np.asarray(patch.centre)
    i, j = position_cells(xy[:, 0], xy[:, 1], patch.heights.shape, patch.resolution)
    r = math.ceil(0.05 / patch.resolution)
    heights = np.where(np.isnan(patch.heights), -np.inf, patch.heights)
    highest = maximum_filter(heights, size=2 * r + 1, mode="nearest")[i, j]
    finite = highest[np.isfinite(highest)]
    return float(finite.max()) if finite.size else max(float(start[2]), float(end[2]))


def run_walk(config: WalkConfig) -> WalkResult:
    """Simulate one walk (see the module docstring); never hangs: time-limited, falls end it."""
    walker = _Walker(config)
    try:
        return walker.run()
    finally:
        if pb.isConnected(walker.client):
            pb.disconnect(walker.client)
