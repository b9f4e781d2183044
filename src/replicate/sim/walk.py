"""One walk: ANYmal C crosses a terrain with a foot and a foothold planner (paper Sec. VI).

:func:`run_walk` builds the world (:mod:`.world`), the robot with its feet (:mod:`.robot`,
:mod:`.feet`), and runs the statically stable crawl of :mod:`.gait` with the planner in the loop
at every step on the ray-cast map of :mod:`.mapping`:

1. the swing leg's nominal foothold is one step length ahead of its previous nominal;
2. its hip-centred 40 x 40 patch is scanned and the planner picks the foothold;
3. the base moves (smoothly, level, at the stance feet's mean height + the nominal height) so
   that the centre of mass lies in the stance feet's triangle shrunk by 0.04 m;
4. the foot swings along a spline 0.08 m above the highest terrain under its path and is lowered
   until it touches; it then holds its touchdown point (a slip shows as base motion).

Joint targets come from :mod:`replicate.kinematics`' closed-form IK of each foot's target in the
planned base frame, sent to PyBullet's position control at 250 Hz; the physics runs at 1 kHz.
A run ends when the robot has travelled ``distance``, falls (|roll| or |pitch| > 35 deg, the base
within 0.25 m of the ground, a body or thigh on the ground, or a non-finite state), gets stuck
(less than 2 cm of progress over 8 steps) or runs out of time.

Bad input is refused before the walk with a ``ValueError`` saying what is wrong: a
:class:`WalkConfig` field out of range, a terrain that cuts into the robot's spawn pose
(:func:`check_spawn`); during the walk, a planner's invalid :class:`~replicate.planner.
FootholdChoice` (:func:`check_choice`).
"""

from __future__ import annotations

import math
import operator
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pybullet as pb
from scipy.ndimage import maximum_filter

from replicate.foot import get_foot
from replicate.kinematics.model import LEGS, inverse_legs, leg_kinematics, standing_pose
from replicate.maps import position_cell, position_cells
from replicate.planner import BaselinePlanner, CnnPlanner, OraclePlanner
from replicate.sim import gait
from replicate.sim.feet import CONTACT_OFFSET, FEET, SOLE_LENGTH
from replicate.sim.mapping import ElevationMap, ElevationMapper, Patch
from replicate.sim.metrics import max_abs_deg, smoothed_over_distance
from replicate.sim.robot import SPAWN_HEIGHT, Robot
from replicate.sim.world import Heightfield, as_heightfield, load_terrain

PLANNERS = ("cnn", "oracle", "baseline")
#: Bump when the controller's behaviour changes: stored platform runs are keyed by it.
SIMULATION_VERSION = 3
TIME_STEP = 1e-3  # [s]
CONTROL_EVERY = 4  # physics steps per control update (250 Hz)
SOLVER_ITERATIONS = 10
SETTLE_TIME = 0.5  # [s] standing before the walk
TOUCHDOWN_FORCE = 30.0  # [N] normal force that ends a swing
FALL_TILT = math.radians(35.0)
FALL_HEIGHT = 0.25  # [m] base above the terrain under it
STUCK_STEPS, STUCK_PROGRESS = 8, 0.02
MIN_SHIFT = 0.3  # [s] shortest base shift (shorter ones make the robot hop)


@dataclass(frozen=True)
class WalkConfig:
    """A walk's parameters. ``terrain``: ``"platform"``, ``"flat"``, a
    :class:`~replicate.sim.world.Heightfield` or an array (axis 0 = x, metres; give
    ``resolution``). ``planner``: ``"cnn"``, ``"oracle"``, ``"baseline"`` or any object with the
    planners' ``plan(elevation, nominal, foot, leg)``."""

    terrain: Any = "platform"
    resolution: float | None = None
    foot: str = "ball"
    planner: Any = "oracle"
    distance: float = 3.0  # [m] along +x
    seed: int = 0  # start offset and map noise
    gui: bool = False
    terrain_seed: int = 0  # the platform's layout (the same for every run of an experiment)
    speed: float = 0.05  # [m/s] reference speed: sets the gait's timing
    step_length: float = 0.16  # [m] default step length
    swing_duration: float = 0.4  # [s]
    clearance: float = 0.08  # [m] swing apex above the terrain under the path
    map_noise: float = 0.004  # [m] Gaussian height noise of the ray-cast map
    map_dropout: float = 0.02  # fraction of missing map cells
    start_jitter: float = 0.03  # [m] the seed moves the start by up to this in x and y
    max_time: float | None = None  # [s] simulated; default 4 x distance / speed + 20 s
    checkpoint: str | Path | None = None  # best.pt for "cnn" (and the oracle's calibration)
    log_period: float = 0.01  # [s]

    def __post_init__(self) -> None:
        if self.foot not in FEET:
            raise ValueError(f"unknown foot {self.foot!r}; the simulation has {FEET}")
        if isinstance(self.planner, str) and self.planner not in PLANNERS:
            raise ValueError(f"unknown planner {self.planner!r}; choose one of {PLANNERS}")
        if isinstance(self.planner, str) and self.planner == "cnn" and self.checkpoint is None:
            raise ValueError("the cnn planner needs a checkpoint (a trained best.pt)")
        positive = ("distance", "speed", "step_length", "swing_duration", "log_period", "clearance")
        for name in positive:
            if not _number(getattr(self, name)) > 0:
                raise ValueError(f"{name} must be a positive number, got {getattr(self, name)!r}")
        for name in ("resolution", "max_time"):  # None: the default
            value = getattr(self, name)
            if value is not None and not _number(value) > 0:
                raise ValueError(f"{name} must be a positive number or None, got {value!r}")
        for name in ("map_noise", "start_jitter"):
            if not _number(getattr(self, name)) >= 0:
                raise ValueError(f"{name} must be a number >= 0, got {getattr(self, name)!r}")
        if not 0 <= _number(self.map_dropout) < 1:
            raise ValueError(f"map_dropout must be a fraction in [0, 1), got {self.map_dropout!r}")
        for name in ("seed", "terrain_seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
        if self.step_length > 0.3:
            raise ValueError(f"step_length {self.step_length} m is beyond a crawl's reach (<= 0.3)")

    @property
    def time_limit(self) -> float:
        return self.max_time or 4.0 * self.distance / self.speed + 20.0

    def describe(self) -> dict[str, Any]:
        """JSON-able parameters (terrain arrays and planner objects by name)."""
        out = asdict(self)
        if not isinstance(self.terrain, str):
            out["terrain"] = type(self.terrain).__name__
        if not isinstance(self.planner, str):
            out["planner"] = type(self.planner).__name__
        out["checkpoint"] = None if self.checkpoint is None else str(self.checkpoint)
        return out


def _number(value: Any) -> float:
    """``value`` as a float, NaN when it is not a finite real number (so every check fails)."""
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
    return float(value) if ok and math.isfinite(value) else math.nan


def spawn_feet(start: np.ndarray, ground: float) -> np.ndarray:
    """World positions ``(4, 3)`` of the soles' lowest points in the spawn pose (standing joint
    angles, heading +x, base ``SPAWN_HEIGHT`` above ``ground``) [m]."""
    local = np.stack([leg_kinematics(leg).forward(standing_pose(leg)[None])[0] for leg in LEGS])
    base = np.array([start[0], start[1], ground + SPAWN_HEIGHT])
    return base + local - np.array([0.0, 0.0, CONTACT_OFFSET])


def check_spawn(field: Heightfield, start: np.ndarray) -> None:
    """``ValueError`` when the terrain cuts into the robot's spawn pose.

    The robot is spawned with its base ``SPAWN_HEIGHT`` above the terrain at ``start`` and its
    soles a few millimetres above it; nowhere under the robot (the rectangle around the four
    feet, widened by half a sole's length) may the terrain rise above the lowest sole. Otherwise
    PyBullet would start with the terrain inside a foot or the body and the walk end as a "fall".
    """
    start = np.asarray(start, dtype=float)
    ground = float(field.height_at(start[0], start[1]))
    soles = spawn_feet(start, ground)
    low = soles[:, :2].min(axis=0) - SOLE_LENGTH / 2
    high = soles[:, :2].max(axis=0) + SOLE_LENGTH / 2
    n = np.ceil((high - low) / (field.resolution / 2)).astype(int) + 1
    x, y = np.meshgrid(np.linspace(low[0], high[0], n[0]), np.linspace(low[1], high[1], n[1]))
    heights = field.height_at(x, y)
    k = np.unravel_index(np.argmax(heights), heights.shape)
    top, limit = float(heights[k]), float(soles[:, 2].min())
    if top > limit + 1e-9:
        raise ValueError(
            f"the terrain cuts into the robot's spawn pose: it rises to {top:.3f} m at (x, y) = "
            f"({x[k]:.3f}, {y[k]:.3f}) m under the robot, {top - limit:.3f} m above the spawned "
            f"soles ({limit:.3f} m: the terrain at the start ({start[0]:.3f}, {start[1]:.3f}) m, "
            f"{ground:.3f} m, + the base's spawn height {SPAWN_HEIGHT} m - the legs' standing "
            f"height); the ground under the robot's start (x in [{low[0]:.2f}, {high[0]:.2f}], "
            f"y in [{low[1]:.2f}, {high[1]:.2f}] m) must not rise above the terrain at the start "
            f"(a user array puts the start 0.7 m from its low-x edge)"
        )


def check_choice(choice: Any, elevation: np.ndarray, resolution: float, planner: Any) -> None:
    """``ValueError`` naming the planner and the problem when its answer is not a foothold on
    the map: an index outside it, a position not finite or off the map (a NaN height only on a
    missing cell, as the built-in planners' fallback gives)."""
    bad = f"the planner {type(planner).__name__} returned an invalid foothold"
    index, position = getattr(choice, "index", None), getattr(choice, "position", None)
    if index is None or position is None:
        raise ValueError(f"{bad}: {choice!r} is not a FootholdChoice (no index or position)")
    try:
        i, j = (operator.index(v) for v in index)
    except (TypeError, ValueError):
        raise ValueError(f"{bad}: index {index!r} is not a pair of integer cells") from None
    sx, sy = elevation.shape
    if not (0 <= i < sx and 0 <= j < sy):
        raise ValueError(f"{bad}: index {(i, j)} lies outside the {sx} x {sy} map")
    try:
        x, y, z = (float(v) for v in position)
    except (TypeError, ValueError):
        raise ValueError(f"{bad}: position {position!r} is not (x, y, z) in metres") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{bad}: position {position!r} is not finite")
    if not math.isfinite(z) and not (math.isnan(z) and math.isnan(elevation[i, j])):
        raise ValueError(
            f"{bad}: position {position!r} has a non-finite height on a mapped cell {(i, j)}"
        )
    half_x, half_y = sx * resolution / 2, sy * resolution / 2
    if abs(x) > half_x + 1e-9 or abs(y) > half_y + 1e-9:
        raise ValueError(
            f"{bad}: position ({x:.3f}, {y:.3f}) m lies outside the map (|x| <= {half_x:.3f}, "
            f"|y| <= {half_y:.3f} m around the hip)"
        )


@dataclass
class WalkResult:
    """What a walk measured. ``log``: one row per ``log_period`` (time, base pose, travelled
    distance, phase, swing leg); ``footholds``: one row per step; ``slips``: one per stance."""

    config: WalkConfig
    travelled_m: float
    fell: bool
    stuck: bool
    stop_reason: str
    max_abs_roll_deg: float  # after the paper's moving average over travelled distance
    max_abs_pitch_deg: float
    max_abs_roll_deg_raw: float
    max_abs_pitch_deg_raw: float
    mean_speed_mps: float
    sim_time_s: float
    wall_time_s: float
    planning_ms: list[float]
    log: pd.DataFrame
    footholds: pd.DataFrame
    slips: pd.DataFrame
    heightfield: Heightfield = field(repr=False)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.nan

    @property
    def max_slip_m(self) -> float:
        return float(self.slips["slip_m"].max()) if len(self.slips) else 0.0

    def summary(self) -> dict[str, Any]:
        """The run as one JSON-able row (notebook 06's ``platform.runs``)."""
        return {
            "foot": self.config.foot,
            "planner": self.config.describe()["planner"],
            "seed": self.config.seed,
            "max_abs_roll_deg": self.max_abs_roll_deg,
            "max_abs_pitch_deg": self.max_abs_pitch_deg,
            "max_abs_roll_deg_raw": self.max_abs_roll_deg_raw,
            "max_abs_pitch_deg_raw": self.max_abs_pitch_deg_raw,
            "mean_speed_mps": self.mean_speed_mps,
            "travelled_m": self.travelled_m,
            "fell": self.fell,
            "stuck": self.stuck,
            "stop_reason": self.stop_reason,
            "steps": len(self.footholds),
            "max_slip_m": self.max_slip_m,
            "mean_slip_m": float(self.slips["slip_m"].mean()) if len(self.slips) else 0.0,
            "planning_ms_median": float(np.median(self.planning_ms)) if self.planning_ms else None,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "real_time_factor": self.real_time_factor,
        }


def make_planner(name: str, checkpoint: str | Path | None):
    """A planner by name; the oracle uses the checkpoint's dataset calibration when given."""
    if name == "cnn":
        return CnnPlanner.from_checkpoint(checkpoint)
    if name == "oracle":
        return OraclePlanner.from_checkpoint(checkpoint) if checkpoint else OraclePlanner()
    return BaselinePlanner()


class _Walker:
    """The walk's state machine (one instance per run)."""

    def __init__(self, config: WalkConfig) -> None:
        self.config = config
        self.rng = np.random.default_rng(config.seed)
        self.field = as_heightfield(config.terrain, config.resolution, config.terrain_seed)
        jitter = config.start_jitter
        self.start = self.rng.uniform(-jitter, jitter, 2) if jitter > 0 else np.zeros(2)
        check_spawn(self.field, self.start)  # before PyBullet: bad input leaves nothing behind
        planner = config.planner
        self.planner = (
            make_planner(planner, config.checkpoint) if isinstance(planner, str) else planner
        )
        self.client = pb.connect(pb.GUI if config.gui else pb.DIRECT)
        pb.setGravity(0, 0, -9.81, physicsClientId=self.client)
        pb.setTimeStep(TIME_STEP, physicsClientId=self.client)
        pb.setPhysicsEngineParameter(
            numSolverIterations=SOLVER_ITERATIONS, physicsClientId=self.client
        )
        self.terrain = load_terrain(self.client, self.field)
        ground = float(self.field.height_at(self.start[0], self.start[1]))
        self.robot = Robot(self.client, config.foot, [*self.start, ground + SPAWN_HEIGHT])
        self.q_cmd = np.array([standing_pose(leg) for leg in LEGS])
        self.robot.reset_joints(self.q_cmd)
        h = self.field.heights
        self.mapper = ElevationMapper(
            self.client,
            self.terrain,
            self.robot.id,
            (float(h.min()) - 0.5, float(h.max()) + 1.5),
            config.map_noise,
            config.map_dropout,
            np.random.default_rng([config.seed, 1]),
        )
        self.map = ElevationMap(self.mapper, self.field.extent)
        self.foot_shape = get_foot(config.foot)
        self.t = 0.0
        self.ticks = 0
        self.log: list[tuple] = []
        self.footholds: list[dict] = []
        self.slips: list[dict] = []
        self.planning_ms: list[float] = []
        self.phase, self.swing_leg = "settle", ""
        self.stop: str | None = None

    # ----------------------------------------------------------------------------- stepping
    def _simulate(self, seconds: float, update) -> bool:
        """Advance ``seconds``; ``update(tau)`` (tau in [0, 1]) sets targets at control ticks and
        may return True to end early. Returns whether it ended early."""
        n = max(1, round(seconds / TIME_STEP))
        for k in range(n):
            if k % CONTROL_EVERY == 0:
                if update is not None and update(k / n):
                    return True
                self._control()
                if self._check_fall():
                    return True
            self.robot.apply_springs()
            pb.stepSimulation(physicsClientId=self.client)
            self.t += TIME_STEP
            self.ticks += 1
            if self.ticks % max(1, round(self.config.log_period / TIME_STEP)) == 0:
                self._log()
        return False

    def _control(self) -> None:
        """Joint targets: every foot's target in the planned base frame through the IK."""
        q, ok = inverse_legs((self.targets - self.base_pos) @ self.base_rotation)
        self.q_cmd[ok] = q[ok]
        self.ik_failures += int((~ok).sum())
        self.robot.command(self.q_cmd)

    def _check_fall(self) -> bool:
        state = self.robot.base_state()
        self.state = state
        finite = np.isfinite(state.position).all() and np.isfinite(state.rpy).all()
        if not finite:
            self.stop = "fell: non-finite state"
            return True
        roll, pitch = state.rpy[0], state.rpy[1]
        ground = float(self.field.height_at(state.position[0], state.position[1]))
        if abs(roll) > FALL_TILT or abs(pitch) > FALL_TILT:
            self.stop = "fell: tilt"
        elif state.position[2] - ground < FALL_HEIGHT:
            self.stop = "fell: base low"
        elif self.robot.body_contact(self.terrain):
            self.stop = "fell: body on the ground"
        return self.stop is not None

    def _log(self) -> None:
        s = self.state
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
        self.targets = None
        self.ik_failures = 0
        self.base_pos = None
        self.base_rotation = np.eye(3)
        self.state = self.robot.base_state()
        self.origin_x = float(self.state.position[0])
        # Settle on the standing joint targets (no IK yet).
        for _ in range(int(SETTLE_TIME / TIME_STEP)):
            self.robot.command(self.q_cmd)
            self.robot.apply_springs()
            pb.stepSimulation(physicsClientId=self.client)
            self.t += TIME_STEP
        self.state = self.robot.base_state()
        self.origin_x = float(self.state.position[0])
        self.targets = self.robot.foot_positions(self.state)
        self.anchors = self.robot.contact_centroids(self.terrain)  # where each stance began
        self.base_pos = self.state.position.copy()
        self.heading = 0.0  # the walk goes along +x
        self.base_rotation = _rotation(np.array([0.0, 0.0, self.state.rpy[2]]))
        com = self.robot.centre_of_mass()
        self.com_offset = ((com - self.state.position) @ self.base_rotation)[:2]
        self.nominal_height = float(self.base_pos[2] - self.targets[:, 2].mean())
        offsets = {leg: self.targets[k, :2] - self.base_pos[:2] for k, leg in enumerate(LEGS)}
        direction = np.array([1.0, 0.0])
        start_feet = {leg: self.targets[k].copy() for k, leg in enumerate(LEGS)}
        self.nominals = {leg: start_feet[leg][:2].copy() for leg in LEGS}
        first = gait.nominal_footholds(start_feet, direction, cfg.step_length, 1)
        lengths = gait.first_step_lengths(start_feet, first)
        n_max = math.ceil(cfg.distance / cfg.step_length * 4) + 8
        sequence = gait.leg_sequence(lengths, n_max)
        shift_time = max(MIN_SHIFT, cfg.step_length / (4 * cfg.speed) - cfg.swing_duration)
        progress: list[float] = []
        for step, leg in enumerate(sequence):
            if self.stop:
                break
            if not self._step(step, leg, offsets[leg], direction, shift_time):
                break
            progress.append(float(self.state.position[0] - self.origin_x))
            if progress[-1] >= cfg.distance:
                self.stop = "distance reached"
                break
            if (
                len(progress) > STUCK_STEPS
                and progress[-1] - progress[-1 - STUCK_STEPS] < STUCK_PROGRESS
            ):
                self.stop = f"stuck: less than {STUCK_PROGRESS} m in {STUCK_STEPS} steps"
                break
            if self.t > cfg.time_limit:
                self.stop = "stuck: out of time"
                break
        else:
            self.stop = self.stop or "out of steps"
        return self._result(time.perf_counter() - wall)

    def _step(
        self, step: int, leg: str, offset: np.ndarray, direction: np.ndarray, shift_time: float
    ) -> bool:
        cfg, k = self.config, LEGS.index(leg)
        # Re-anchor on the measured state: targets where the feet are, the plan from where the
        # base is (heading and level kept), so that small slips never leave the legs fighting
        # over inconsistent targets.
        self.state = self.robot.base_state()
        self.targets = self.robot.foot_positions(self.state)
        self.base_pos = self.state.position.copy()
        start_rpy = _unwrap_rpy(self.state.rpy, self.heading)
        self.base_rotation = _rotation(start_rpy)
        # The nominal foothold the shift aims the support at, from where the base is now.
        previous = self.nominals[leg]
        nominal_xy = gait.reference_nominal(
            previous, self.base_pos[:2], offset, direction, cfg.step_length
        )
        level = np.array([0.0, 0.0, self.heading])  # the shift levels the base and turns it back
        # Shift the base over the stance triangle, towards the stance the nominal step makes.
        stance = [j for j in range(4) if j != k]
        stance_xy = self.targets[stance, :2]
        desired = (self.targets[stance, :2].sum(axis=0) + nominal_xy) / 4
        goal_xy = gait.support_target(stance_xy, desired, self.com_offset)
        goal_z = float(self.targets[stance, 2].mean()) + self.nominal_height
        start_pos = self.base_pos.copy()
        goal = np.array([goal_xy[0], goal_xy[1], goal_z])
        self.phase, self.swing_leg = "shift", leg

        def shift(tau: float) -> bool:
            blend = gait.smoothstep(tau)
            self.base_pos = start_pos + (goal - start_pos) * blend
            self.base_rotation = _rotation(start_rpy + (level - start_rpy) * blend)
            return False

        distance = float(np.linalg.norm(goal - start_pos))
        if self._simulate(max(shift_time, distance / (2 * cfg.speed)), shift):
            return False
        self.base_pos = goal
        self.base_rotation = _rotation(level)
        # The nominal again from where the shift really left the base: the support triangle can
        # hold the base back (stance feet placed short), and a nominal from before the shift
        # would then lie that much further ahead of the hip, out of reach.
        nominal_xy = gait.reference_nominal(
            previous, self.state.position[:2], offset, direction, cfg.step_length, True
        )
        self.nominals[leg] = nominal_xy
        # Map around the robot, then plan on the swing leg's hip-centred patch (the hip where
        # the base now stands, as the foot will land).
        self.map.update((self.state.position[0], self.state.position[1]), (0.75, 0.7))
        hip = self.robot.hip_positions(self.state)[k]
        patch = self.map.patch((hip[0], hip[1]))
        elevation = patch.heights - hip[2]
        try:
            nominal = position_cell(tuple(nominal_xy - hip[:2]), elevation.shape, patch.resolution)
        except ValueError:
            self.stop = "stuck: nominal foothold outside the map"
            return False
        t0 = time.perf_counter()
        choice = self.planner.plan(elevation, nominal, self.foot_shape, leg)
        self.planning_ms.append((time.perf_counter() - t0) * 1e3)
        check_choice(choice, elevation, patch.resolution, self.planner)
        x, y = hip[0] + choice.position[0], hip[1] + choice.position[1]
        z = hip[2] + choice.position[2]
        if not np.isfinite(z):  # the nominal fallback on a missing cell: the patch's median
            z = float(np.nanmedian(patch.heights)) if np.isfinite(patch.heights).any() else 0.0
        foothold = np.array([x, y, z])
        # Swing.
        self.phase = "swing"
        lift = self.targets[k].copy()
        land = foothold + np.array([0.0, 0.0, CONTACT_OFFSET])
        apex = gait.swing_apex(lift, land, _terrain_max(patch, lift, land), cfg.clearance)
        touched = {"done": False}

        def swing(tau: float) -> bool:
            self.targets[k] = gait.swing_point(lift, land, apex, tau)
            if tau > 0.7 and self.robot.contact_forces(self.terrain)[k] > TOUCHDOWN_FORCE:
                touched["done"] = True
                return True
            return False

        ended = self._simulate(cfg.swing_duration, swing)
        if self.stop:
            return False
        if not ended:  # lower further (up to 5 cm below the plan) until the foot touches
            lowest = land - np.array([0.0, 0.0, 0.05])

            def lower(tau: float) -> bool:
                self.targets[k] = land + (lowest - land) * tau
                if self.robot.contact_forces(self.terrain)[k] > TOUCHDOWN_FORCE:
                    touched["done"] = True
                    return True
                return False

            self._simulate(0.5, lower)
            if self.stop:
                return False
        touchdown = self.robot.foot_positions(self.robot.base_state())[k]
        self.targets[k] = touchdown
        touched["done"] = touched["done"] or self.robot.contact_forces(self.terrain)[k] > 1.0
        self.footholds.append(
            {
                "step": step,
                "leg": leg,
                "nominal_x": nominal_xy[0],
                "nominal_y": nominal_xy[1],
                "planned_x": foothold[0],
                "planned_y": foothold[1],
                "planned_z": foothold[2],
                "touchdown_x": touchdown[0],
                "touchdown_y": touchdown[1],
                "touchdown_z": touchdown[2] - CONTACT_OFFSET,
                "cost": choice.cost,
                "feasible": choice.feasible,
                "contact": touched["done"],
                "t": self.t,
            }
        )
        self._record_slips(k)
        return True

    def _record_slips(self, swung: int) -> None:
        """After a touchdown: how far each stance foot's contact has moved on the terrain since
        it touched down (PyBullet's contact points, so a ball rolling on its sphere is no slip);
        the swung foot's contact starts a new stance."""
        contacts = self.robot.contact_centroids(self.terrain)
        for j, leg in enumerate(LEGS):
            if j != swung and np.isfinite(contacts[j]).all() and np.isfinite(self.anchors[j]).all():
                slip = float(np.linalg.norm(contacts[j, :2] - self.anchors[j, :2]))
                self.slips.append({"t": self.t, "leg": leg, "slip_m": slip})
        self.anchors[swung] = contacts[swung]

    def _result(self, wall: float) -> WalkResult:
        columns = ["t", "x", "y", "z", "roll", "pitch", "yaw", "travelled", "phase", "swing_leg"]
        log = pd.DataFrame(self.log, columns=columns)
        walking = log[log["phase"] != "settle"]
        travelled = float(walking["travelled"].iloc[-1]) if len(walking) else 0.0
        if len(walking) > 1:
            d = walking["travelled"].to_numpy()
            _, roll = smoothed_over_distance(d, walking["roll"].to_numpy())
            _, pitch = smoothed_over_distance(d, walking["pitch"].to_numpy())
            duration = float(walking["t"].iloc[-1] - walking["t"].iloc[0])
        else:
            roll = pitch = np.array([])
            duration = 0.0
        stop = self.stop or "ended"
        pb.disconnect(self.client)
        return WalkResult(
            config=self.config,
            travelled_m=travelled,
            fell=stop.startswith("fell"),
            stuck=stop.startswith("stuck"),
            stop_reason=stop,
            max_abs_roll_deg=max_abs_deg(roll),
            max_abs_pitch_deg=max_abs_deg(pitch),
            max_abs_roll_deg_raw=max_abs_deg(walking["roll"].to_numpy()),
            max_abs_pitch_deg_raw=max_abs_deg(walking["pitch"].to_numpy()),
            mean_speed_mps=travelled / duration if duration > 0 else 0.0,
            sim_time_s=self.t,
            wall_time_s=wall,
            planning_ms=self.planning_ms,
            log=log,
            footholds=pd.DataFrame(self.footholds),
            slips=pd.DataFrame(self.slips, columns=["t", "leg", "slip_m"]),
            heightfield=self.field,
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
