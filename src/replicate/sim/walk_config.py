"""A walk's parameters (:class:`WalkConfig`) and the simulation's constants: its time step and
control rates, the scans, the re-planning, tilt-feedback and swing rules, and the termination
thresholds (:mod:`replicate.sim.walk` runs them)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from replicate.cost import ALPHA_D
from replicate.sim.feet import FEET
from replicate.sim.robot import FRICTION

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
    "WalkConfig",
]

PLANNERS = ("cnn", "oracle", "baseline")
#: A walk's slips table: when each loaded stance ended [s], its leg, its slip [m], how long it
#: was loaded [s] and the footholds row it began at (-1: the standing start).
SLIP_COLUMNS = ("t", "leg", "slip_m", "duration_s", "row")
#: Bump when the controller's behaviour changes: stored platform runs are keyed by it.
SIMULATION_VERSION = 8
TIME_STEP = 2e-3  # [s]
CONTROL_EVERY = 2  # physics steps per control update (250 Hz); the joint impedance every step
BODY_CHECK_EVERY = 10  # physics steps between checks for a body on the ground (50 Hz)
CHECK_EVERY = BODY_CHECK_EVERY // CONTROL_EVERY  # control updates between those checks
START_SCAN = (1.0, 0.8)  # [m] half-size of the start area mapped before the robot stands in it
#: [m] half-size of the window scanned before each plan: the swing leg's 40 x 40 patch (0.4 m
#: from its hip) and a cell more, 1,764 rays (a 1.5 x 1.4 m window around the base took 5,400
#: and 8 % of a walk's wall time)
PLAN_SCAN = (0.42, 0.42)
REPLAN_DISTANCE = 0.03  # [m]: the re-planning rule, with REPLAN_TILT
REPLAN_TILT = math.radians(3.0)  # [rad]
LOAD_RAMP = 0.3  # share of a shift over which a leg's load fades in or out
LIFTED = 0.3  # swing phase at which the lift is done (gait.swing_point)
DESCENT = 0.7  # swing phase at which the descent begins
SHANK_HEIGHT = 0.05  # [m] a swing contact this far above the FOOT frame is the shank's
SOLVER_ITERATIONS = 10
#: Task-space feedback on the swing foot's horizontal error: the IK target leads the path by
#: this multiple of the measured error, dividing the joint impedance's steady lag (the HAA's
#: 0.5 cm inwards) by 1 + the gain.
SWING_FEEDBACK = 1.0
SWING_LEAD_LIMIT = 0.02  # [m] the largest lead (a swing's lag is under 2 cm; a blocked foot's not)
#: Base roll/pitch feedback (:class:`replicate.sim.tilt.TiltFeedback`): proportional gain,
#: integral gain [1/s] and the integral's clamp [rad s] (at most 1.7 deg of correction from the
#: integral). Chosen by measurement on 1 m flat walks (soft feet, 2 seeds, both planners): max
#: raw tilt without feedback 1.5-1.9 deg; 1/5: 1.2-1.5; 1.5/10: 1.3-1.5; 2/10: about the same;
#: 3/20 oscillates (slip 2.5-5 cm).
TILT_GAIN = 1.5
TILT_INTEGRAL_GAIN = 10.0
TILT_INTEGRAL_LIMIT = 0.003
#: [rad] the largest correction, the re-planning rule's tilt: a foot caught on an obstacle
#: tilts the base far more, and the feedback must not turn that into a push over.
TILT_LIMIT = REPLAN_TILT
SETTLE_TIME = 0.5  # [s] standing before the walk
TOUCHDOWN_FORCE = 30.0  # [N] normal force that ends a swing
FALL_TILT = math.radians(35.0)
FALL_HEIGHT = 0.25  # [m] base above the terrain under it
STUCK_STEPS = 8  # steps of the stuck rule
STUCK_PROGRESS = 0.02  # [m] progress over them below which a walk is stuck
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
    # [m] Gaussian height noise of the ray-cast map: a RealSense D435's depth RMS at 0.5 m
    # (docs/deviations.md row 26); 4 mm until issue 25
    map_noise: float = 0.001
    map_dropout: float = 0.02  # fraction of missing map cells
    start_jitter: float = 0.03  # [m] the seed moves the start by up to this in x and y
    max_time: float | None = None  # [s] simulated; default 4 x distance / speed + 20 s
    # best.pt for "cnn"; for every planner the calibration of the oracle and of the per-step
    # measures' yardstick (replicate.sim.steps); the default label spec and class table if None
    checkpoint: str | Path | None = None
    log_period: float = 0.01  # [s]
    alpha_d: float = ALPHA_D  # [classes per metre] eq. 2's weight for "cnn" and "oracle"
    # Coulomb friction of the foot-terrain pair: set on the feet's links, the terrain's is 1.0
    # and Bullet multiplies the two (replicate.sim.robot.Robot)
    friction: float = FRICTION

    def __post_init__(self) -> None:
        if self.foot not in FEET:
            raise ValueError(f"unknown foot {self.foot!r}; the simulation has {FEET}")
        if isinstance(self.planner, str) and self.planner not in PLANNERS:
            raise ValueError(f"unknown planner {self.planner!r}; choose one of {PLANNERS}")
        if isinstance(self.planner, str) and self.planner == "cnn" and self.checkpoint is None:
            raise ValueError("the cnn planner needs a checkpoint (a trained best.pt)")
        positive = (
            "distance",
            "speed",
            "step_length",
            "swing_duration",
            "log_period",
            "clearance",
            "friction",
        )
        for name in positive:
            if not _number(getattr(self, name)) > 0:
                raise ValueError(f"{name} must be a positive number, got {getattr(self, name)!r}")
        for name in ("resolution", "max_time"):  # None: the default
            value = getattr(self, name)
            if value is not None and not _number(value) > 0:
                raise ValueError(f"{name} must be a positive number or None, got {value!r}")
        for name in ("map_noise", "start_jitter", "alpha_d"):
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
