"""What a walk measured (:class:`WalkResult`, its one-row summary) and how it is built from what
the walk recorded (:class:`WalkRecord`, :func:`build_result`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from replicate.foot import FootShape
from replicate.planner import OraclePlanner
from replicate.sim import causes, steps
from replicate.sim.metrics import max_abs_deg, smoothed_over_distance, walk_digest
from replicate.sim.walk_config import SLIP_COLUMNS, WalkConfig
from replicate.sim.walk_planning import StepPlan
from replicate.sim.world import Heightfield

__all__ = [
    "LOG_COLUMNS",
    "WalkRecord",
    "WalkResult",
    "build_result",
    "foothold_row",
    "footholds_table",
    "slips_table",
    "stance_table",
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
    ik_failures: int = 0  # control ticks x legs out of reach in both frames (leg_joint_targets)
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


@dataclass(frozen=True)
class WalkRecord:
    """What a walk collected, row by row, before it is measured: the log (one tuple per
    ``log_period``: t, x, y, z, roll, pitch, yaw, travelled, phase, swing leg), the footholds
    (one dict per step), the slips (one per loaded stance, :data:`SLIP_COLUMNS`), the stances
    the controller used (:data:`replicate.sim.steps.STANCE_COLUMNS`) and the events
    (:mod:`replicate.sim.causes`)."""

    log: list
    footholds: list[dict]
    slips: list[dict]
    stances: list[dict]
    events: list


#: The log's columns (:attr:`WalkRecord.log`).
LOG_COLUMNS = ("t", "x", "y", "z", "roll", "pitch", "yaw", "travelled", "phase", "swing_leg")


def footholds_table(
    record: WalkRecord,
    log: pd.DataFrame,
    field: Heightfield,
    yardstick: OraclePlanner,
    foot_shape: FootShape,
) -> pd.DataFrame:
    """The footholds, each with its offsets (from the nominal; the planner's move, the
    controller's miss, the settling), ``J_e`` and class at the nominal and at touchdown on the
    true terrain (``yardstick``, :func:`replicate.sim.steps.cell_measures`), and its stance's
    slip and tilt residual (:func:`replicate.sim.steps.stance_measures`)."""
    table = pd.DataFrame(record.footholds)
    if table.empty:
        return table
    touchdown = table[["touchdown_x", "touchdown_y"]].to_numpy()
    nominal = table[["nominal_x", "nominal_y"]].to_numpy()
    planned = table[["planned_x", "planned_y"]].to_numpy()
    first = table[["first_contact_x", "first_contact_y"]].to_numpy()
    table["offset_m"] = np.hypot(*(touchdown - nominal).T)
    table["moved_planned_m"] = np.hypot(*(planned - nominal).T)  # what the planner did
    table["tracking_m"] = np.hypot(*(touchdown - planned).T)  # what the controller missed
    table["settle_m"] = np.hypot(*(touchdown - first).T)  # of it, while the sole loaded
    measures = []
    for row, hip in zip(
        table.itertuples(index=False),
        table[["plan_hip_x", "plan_hip_y", "plan_hip_z"]].to_numpy(),
        strict=True,
    ):  # one patch per step: where the foot was planned, on the true terrain
        patch = steps.terrain_patch(field, hip, resolution=yardstick.resolution)
        offsets = [
            (row.nominal_x - hip[0], row.nominal_y - hip[1]),
            (row.touchdown_x - hip[0], row.touchdown_y - hip[1]),
        ]
        (je_n, class_n), (je_t, class_t) = steps.cell_measures(
            yardstick, patch, row.leg, foot_shape, offsets
        )
        measures.append((je_n, je_t, class_n, class_t))
    columns = ["j_e_nominal", "j_e_touchdown", "class_nominal", "class_touchdown"]
    table[columns] = np.array(measures, dtype=float)
    per_stance = steps.stance_measures(len(table), slips_table(record), stance_table(record, log))
    return pd.concat([table, per_stance], axis=1)


def slips_table(record: WalkRecord) -> pd.DataFrame:
    """One row per loaded stance (:data:`SLIP_COLUMNS`)."""
    return pd.DataFrame(record.slips, columns=list(SLIP_COLUMNS))


def stance_table(record: WalkRecord, log: pd.DataFrame) -> pd.DataFrame:
    """Per stance the controller used, its tilt residual (:func:`steps.stance_residuals`)."""
    return steps.stance_residuals(pd.DataFrame(record.stances), log)


def build_result(
    config: WalkConfig,
    record: WalkRecord,
    *,
    stop: str,
    step_starts: list[float],
    sim_time: float,
    wall_time: float,
    planning_ms: list[float],
    field: Heightfield,
    yardstick: OraclePlanner,
    foot_shape: FootShape,
    counts: tuple[int, int, int],
    tracking: tuple[float, float],
) -> WalkResult:
    """A walk's :class:`WalkResult` from its record: the travelled distance and speed, max
    |roll| and |pitch| (smoothed over distance, Figs. 11 and 14, and raw), the stop's cause
    from the events of its last steps (:func:`replicate.sim.causes.stop_cause`), the tables.
    ``counts``: swing collisions, IK failures, replans; ``tracking``: the joints' RMS and largest
    tracking error [deg]."""
    log = pd.DataFrame(record.log, columns=list(LOG_COLUMNS))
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
    enough = len(step_starts) >= causes.WINDOW_STEPS
    window = step_starts[-causes.WINDOW_STEPS] if enough else 0.0
    cause = causes.stop_cause(stop, record.events, window)
    swing_collisions, ik_failures, replans = counts
    return WalkResult(
        config=config,
        travelled_m=travelled,
        fell=stop.startswith("fell"),
        stuck=stop.startswith("stuck"),
        stop_reason=stop,
        stop_cause=cause,
        stop_detail=causes.stop_detail(record.events, window, cause) if cause else "",
        max_abs_roll_deg=max_abs_deg(roll),
        max_abs_pitch_deg=max_abs_deg(pitch),
        max_abs_roll_deg_raw=max_abs_deg(walking["roll"].to_numpy()),
        max_abs_pitch_deg_raw=max_abs_deg(walking["pitch"].to_numpy()),
        mean_speed_mps=travelled / duration if duration > 0 else 0.0,
        sim_time_s=sim_time,
        wall_time_s=wall_time,
        planning_ms=planning_ms,
        log=log,
        footholds=footholds_table(record, log, field, yardstick, foot_shape),
        slips=slips_table(record),
        stances=stance_table(record, log),
        heightfield=field,
        swing_collisions=swing_collisions,
        ik_failures=ik_failures,
        replans=replans,
        joint_tracking_rms_deg=tracking[0],
        joint_tracking_max_deg=tracking[1],
        events=tuple(record.events),
    )


def foothold_row(
    step: int,
    leg: str,
    nominal: np.ndarray,
    measures: dict[str, Any],
    plan: StepPlan,
    touchdown: np.ndarray,
    contact: bool,
    sole_contacts: int,
    t: float,
) -> dict[str, Any]:
    """A step's row of the footholds table (:func:`footholds_table`) as the walk records it at
    touchdown: the nominal foothold (``measures``: its ``offset`` from the hip in the base frame,
    its step ``fraction`` and workspace ``margin``), the planned foothold and the hip it was
    planned from, where the sole touched down, PyBullet's contact points there, the exact
    oracle's cost and the planner's, feasibility, the patch's missing share, whether a contact
    was felt, the time [s] and the plan's timing [ms]."""
    offset, fraction, margin = measures["offset"], measures["fraction"], measures["margin"]
    return {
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
        "sole_contacts": sole_contacts,
        "cost": plan.cost,
        "planner_cost": plan.choice.cost,
        "feasible": plan.choice.feasible,
        "patch_missing": plan.patch_missing,
        "contact": contact,
        "t": t,
        **plan.timing,
    }
