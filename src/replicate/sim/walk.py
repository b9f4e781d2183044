"""One walk: ANYmal C crosses a terrain with a foot and a foothold planner (paper Sec. VI).

:func:`run_walk` builds the world (:mod:`.world`), maps the start area before the robot stands
in it, loads the robot with its feet (:mod:`.robot`, :mod:`.feet`), and runs the statically
stable crawl of :mod:`.gait` with the planner in the loop at every step on the ray-cast map of
:mod:`.mapping`. A step is five phases (:class:`_Walker`):

1. *shift*: the swing leg's nominal foothold is one step beyond its previous nominal, shortened
   until it lies >= 5 cm inside the leg's workspace; the base moves to free_gait's geometric pose
   on the stance (over the support triangle of the three stance feet shrunk by 0.04 m, at the
   feet's mean height + the nominal height, raised or lowered until every foot, the standing
   swing leg's too, is >= 2 cm inside its workspace, :func:`~replicate.sim.gait.reach_height`,
   oriented by :func:`~replicate.sim.gait.stance_orientation`) while the swing leg's load fades;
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

Joint targets come from :mod:`replicate.kinematics`' closed-form IK at 250 Hz
(:mod:`replicate.sim.walk_control`, the robot in its world at the control rate, which the step's
state machine :class:`_Walker` runs on). The plan is kept from step to step; it restarts from
the measured pose only when the base is 3 cm or 3 deg off it (``replans``). A run ends when the
robot has travelled ``distance``, falls (|roll| or |pitch| > 35 deg, the base within 0.25 m of
the ground, a body or thigh on the ground, or a non-finite state), gets stuck (less than 2 cm of
progress over 8 steps; the reason names swing collisions when half of those swings had one) or
runs out of time; a fall or a stall names its cause from the events of the steps before it
(:mod:`replicate.sim.causes`: reach, support, slip, collision, other).

Bad input is refused before the walk with a ``ValueError`` saying what is wrong: a
:class:`WalkConfig` field out of range, a terrain that cuts into the robot's spawn pose
(:func:`check_spawn`); during the walk, a planner's invalid :class:`~replicate.planner.
FootholdChoice` (:func:`check_choice`).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pybullet as pb

from replicate.cost import NoFeasibleFoothold
from replicate.foot import get_foot
from replicate.kinematics.model import LEGS, inverse_legs
from replicate.kinematics.workspace import workspace_margin
from replicate.maps import position_cell
from replicate.planner import OraclePlanner
from replicate.sim import gait
from replicate.sim.feet import CONTACT_OFFSET
from replicate.sim.mapping import terrain_max_along
from replicate.sim.robot import SPAWN_HEIGHT
from replicate.sim.termination import stall_cause, stall_reason
from replicate.sim.walk_checks import check_choice, check_spawn, spawn_feet, standing_feet
from replicate.sim.walk_config import (
    DESCENT,
    LIFTED,
    LOAD_RAMP,
    MIN_SHIFT,
    PLAN_SCAN,
    PLANNERS,
    REPLAN_DISTANCE,
    REPLAN_TILT,
    SETTLE_TIME,
    SIMULATION_VERSION,
    STUCK_STEPS,
    TIME_STEP,
    TOUCHDOWN_FORCE,
    WalkConfig,
)
from replicate.sim.walk_control import Push, WalkController, base_rotation, unwrap_rpy
from replicate.sim.walk_planning import StepPlan, make_planner
from replicate.sim.walk_result import WalkRecord, WalkResult, build_result, foothold_row
from replicate.sim.world import as_heightfield

__all__ = [
    "DESCENT",
    "LIFTED",
    "LOAD_RAMP",
    "MIN_SHIFT",
    "PLANNERS",
    "PLAN_SCAN",
    "REPLAN_DISTANCE",
    "REPLAN_TILT",
    "SETTLE_TIME",
    "SIMULATION_VERSION",
    "STUCK_STEPS",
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


class _Walker(WalkController):
    """The walk's state machine (one instance per run): a step is the phases :meth:`_shift`,
    :meth:`_plan`, :meth:`_swing`, :meth:`_touchdown` and :meth:`_record`."""

    def __init__(self, config: WalkConfig, push: Push | None = None) -> None:
        self.config = config
        self.push = push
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
        self._start()
        self.foot_shape = get_foot(config.foot)
        self.nominal_stance = standing_feet()
        self.direction = np.array([1.0, 0.0])  # the walk goes along +x
        # The step state machine's records and plan (the control state: WalkController).
        self.footholds: list[dict] = []
        self.planning_ms: list[float] = []
        self.replans = 0
        self.swing_collisions = 0
        self.collided = [False] * STUCK_STEPS  # the latest steps' swings, for stop_reason
        self.stances: list[dict] = []  # the controller's stance of each shift (steps.py)
        self.step_starts: list[float] = []  # [s] when each step began
        self._reach_margin = math.nan  # the feet's smallest workspace margin at the shift
        self.nominals = {leg: self.targets[k, :2].copy() for k, leg in enumerate(LEGS)}
        self.nominal_height = float(SPAWN_HEIGHT)
        self.com_offset = np.zeros(2)
        self.shift_time = max(
            MIN_SHIFT, config.step_length / (4 * config.speed) - config.swing_duration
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
        """Stand (:meth:`~replicate.sim.walk_control.WalkController._stand`), then take the
        nominal footholds, the centre of mass's offset and the nominal height from it."""
        self._stand()
        self.nominals = {leg: self.targets[k, :2].copy() for k, leg in enumerate(LEGS)}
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
        measured = unwrap_rpy(state.rpy, self.base_rpy[2])
        off_distance = float(np.linalg.norm(state.position - self.base_pos))
        off_tilt = float(np.abs(measured[:2] - self.base_rpy[:2]).max())
        if off_distance > REPLAN_DISTANCE or off_tilt > REPLAN_TILT:
            self.replans += 1
            self.base_pos = state.position.copy()
            self.base_rpy = measured
            self.base_rotation = base_rotation(measured)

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
        goal_rpy = unwrap_rpy(goal_rpy, self.base_rpy[2])
        goal_z = float(self.targets[:, 2].mean()) + self.nominal_height
        start_pos, start_rpy = self.base_pos.copy(), self.base_rpy.copy()
        # Every foot, the swing leg's too: it stands, loaded at first, until the shift ends,
        # while the base moves away from it over the other three.
        goal, self._reach_margin = gait.reach_height(
            np.array([goal_xy[0], goal_xy[1], goal_z]),
            base_rotation(goal_rpy),
            self.targets,
            list(LEGS),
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
            self.base_rotation = base_rotation(self.base_rpy)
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
        self.base_rotation = base_rotation(goal_rpy)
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
        highest = terrain_max_along(plan.patch, lift, land)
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

    def _record(self, step, leg, nominal, fraction, margin, plan: StepPlan, touchdown, contact):
        """The step's row of the footholds table (:func:`~.walk_result.foothold_row`)."""
        hip = self.robot.hip_positions(self.state)[LEGS.index(leg)]
        offset = (np.append(nominal, hip[2]) - hip) @ self.base_rotation
        measures = {"fraction": fraction, "margin": margin, "offset": offset}
        self.footholds.append(
            foothold_row(
                step, leg, nominal, measures, plan, touchdown, contact, self._sole_contacts, self.t
            )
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


def run_walk(config: WalkConfig, push: Push | None = None) -> WalkResult:
    """Simulate one walk (see the module docstring); never hangs: time-limited, falls end it.

    ``push(t)``: an external force on the base at its centre of mass [N, world frame] at each 2 ms
    physics step, from the simulation's time ``t`` [s] (the settling included), or None for no
    force at that step (a push-recovery experiment). It is not part of the run's key: walks
    with a push are not stored by the experiments."""
    walker = _Walker(config, push)
    try:
        return walker.run()
    finally:
        if pb.isConnected(walker.client):
            pb.disconnect(walker.client)
