"""What a walk measured (:class:`WalkResult`) and its one-row summary."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from replicate.sim import causes
from replicate.sim.metrics import walk_digest
from replicate.sim.walk_config import WalkConfig
from replicate.sim.world import Heightfield

__all__ = [
    "WalkResult",
]


@dataclass
class WalkResult:
    """What a walk measured. ``log``: one row per ``log_period`` (time, base pose, travelled
    distance, phase, swing leg); ``footholds``: one row per step; ``slips``: one per stance."""

    config: WalkConfig
    travelled_m: float
    fell: bool
    stuck: bool
    stop_reason: str
    stop_cause: str  # a fall's or a stall's cause (replicate.sim.causes.CAUSES), "" otherwise
    stop_detail: str  # its first event, in words
    max_abs_roll_deg: float  # after a 0.1 m moving average over travelled distance (metrics)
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
    stances: pd.DataFrame  # one row per base shift (steps.STANCE_COLUMNS)
    heightfield: Heightfield = field(repr=False)
    swing_collisions: int = 0  # swings that touched the terrain before their descent
    ik_failures: int = 0  # control ticks x legs whose target had no IK solution
    replans: int = 0  # times the base plan restarted from the measured pose
    joint_tracking_rms_deg: float = 0.0  # actuated joints' q* - q over the physics steps
    joint_tracking_max_deg: float = 0.0

    events: tuple = ()  # replicate.sim.causes.Event of the walk, in time order

    def events_of(self, cause: str) -> int:
        """How many (step, leg) had an event of ``cause`` (:mod:`~replicate.sim.causes`)."""
        return sum(e.cause == cause for e in self.events)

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
            "alpha_d": self.config.alpha_d,
            "max_abs_roll_deg": self.max_abs_roll_deg,
            "max_abs_pitch_deg": self.max_abs_pitch_deg,
            "max_abs_roll_deg_raw": self.max_abs_roll_deg_raw,
            "max_abs_pitch_deg_raw": self.max_abs_pitch_deg_raw,
            "mean_speed_mps": self.mean_speed_mps,
            "travelled_m": self.travelled_m,
            "fell": self.fell,
            "stuck": self.stuck,
            "stop_reason": self.stop_reason,
            "stop_cause": self.stop_cause,
            "stop_detail": self.stop_detail,
            "steps": len(self.footholds),
            "max_slip_m": self.max_slip_m,
            "mean_slip_m": float(self.slips["slip_m"].mean()) if len(self.slips) else 0.0,
            "planning_ms_median": float(np.median(self.planning_ms)) if self.planning_ms else None,
            # the plan's network, and the ray casts and patch before it (footholds' columns)
            "network_ms_median": _column_median(self.footholds, "network_ms"),
            "map_ms_median": _column_median(self.footholds, "map_ms"),
            "swing_collisions": self.swing_collisions,
            "ik_failures": self.ik_failures,
            **{f"events_{c}": self.events_of(c) for c in causes.CAUSES[:-1]},
            "walk_digest": walk_digest(self.footholds),
            "median_tracking_m": _column_median(self.footholds, "tracking_m"),
            "replans": self.replans,
            "joint_tracking_rms_deg": self.joint_tracking_rms_deg,
            "joint_tracking_max_deg": self.joint_tracking_max_deg,
            "min_nominal_margin_m": (
                float(self.footholds["nominal_margin_m"].min()) if len(self.footholds) else None
            ),
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "real_time_factor": self.real_time_factor,
        }


def _column_median(table: pd.DataFrame, column: str) -> float | None:
    """The median of a column's finite values; ``None`` when it has none."""
    values = table[column].dropna() if column in table else ()
    return float(np.median(values)) if len(values) else None
