"""Walk metrics: base roll and pitch over travelled distance (raw and with the paper's moving
average, Figs. 11 and 14), speed, slips, and summaries over seeds with 95 % intervals."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pandas as pd
from scipy import stats

__all__ = [
    "COMMON_DISTANCE",
    "COMPARED",
    "MOVED",
    "SMOOTHING_DISTANCE",
    "STEP_MEASURES",
    "WALK_COLUMNS",
    "compare_planners",
    "compare_steps",
    "difference_interval",
    "foothold_offsets",
    "max_abs_deg",
    "max_abs_within",
    "mean_interval",
    "smoothed_over_distance",
    "step_means",
    "summarise_runs",
    "walk_digest",
]

#: Window of the moving average over travelled distance [m] (about one step of the crawl: it
#: removes the back-and-forth of the static walk, as the paper's figures do).
SMOOTHING_DISTANCE = 0.1


def smoothed_over_distance(
    distance: np.ndarray,
    values: np.ndarray,
    window: float = SMOOTHING_DISTANCE,
    step: float = 0.005,
) -> tuple[np.ndarray, np.ndarray]:
    """``values`` resampled on a regular grid of travelled ``distance`` (``step`` apart, the
    last sample at each distance kept when the base goes back) and averaged over ``window``."""
    distance, values = np.asarray(distance, dtype=float), np.asarray(values, dtype=float)
    if distance.size < 2:
        return distance, values
    reach = np.maximum.accumulate(distance)  # travelled distance never decreases on the grid
    grid = np.arange(reach[0], reach[-1] + step / 2, step)
    if grid.size < 2:
        return grid, np.full(grid.size, float(np.mean(values)))
    index = np.searchsorted(reach, grid, side="right") - 1
    resampled = values[np.clip(index, 0, len(values) - 1)]
    width = max(1, round(window / step))
    kernel = np.ones(width) / width
    padded = np.pad(resampled, (width // 2, width - 1 - width // 2), mode="edge")
    return grid, np.convolve(padded, kernel, mode="valid")


#: Stretch over which every run is compared like for like (runs that stop early cover less) [m].
COMMON_DISTANCE = 1.0


def max_abs_within(
    log: pd.DataFrame,
    key: str,
    distance: float = COMMON_DISTANCE,
    window: float = SMOOTHING_DISTANCE,
) -> float:
    """Max |``key``| [deg] of the moving average over the first ``distance`` metres travelled."""
    walking = log[log["phase"] != "settle"]
    if len(walking) < 2:
        return math.nan
    grid, smooth = smoothed_over_distance(
        walking["travelled"].to_numpy(), walking[key].to_numpy(), window
    )
    inside = grid <= distance
    return max_abs_deg(smooth[inside]) if inside.any() else math.nan


def max_abs_deg(values_rad: np.ndarray) -> float:
    values = np.asarray(values_rad, dtype=float)
    return float(np.degrees(np.max(np.abs(values)))) if values.size else math.nan


def mean_interval(values, confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and its Student-t ``confidence`` interval ``(mean, low, high)``; NaN-free input."""
    x = np.asarray([v for v in values if np.isfinite(v)], dtype=float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if x.size == 1:
        return mean, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return mean, mean - half, mean + half


def summarise_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """Per (foot, planner): mean and 95 % interval of max |roll|, |pitch| (smoothed, raw, and
    over the first :data:`COMMON_DISTANCE`), speed and travelled distance, the medians of max
    |roll| and |pitch| (a fall's 35 deg moves the mean, not the median), and counts of falls and
    stuck runs."""
    rows = []
    for (foot, planner), group in runs.groupby(["foot", "planner"], sort=False):
        row = {"foot": foot, "planner": planner, "runs": len(group)}
        for key in (
            "max_abs_roll_deg",
            "max_abs_pitch_deg",
            "max_abs_roll_deg_raw",
            "max_abs_pitch_deg_raw",
            "mean_speed_mps",
            "travelled_m",
            "max_slip_m",
            "max_abs_roll_deg_1m",
            "max_abs_pitch_deg_1m",
        ):
            mean, low, high = mean_interval(group[key])
            row[key] = mean
            row[f"{key}_ci95"] = [low, high]
        for key in ("max_abs_roll_deg", "max_abs_pitch_deg"):  # robust to a few falls' 35 deg
            row[f"{key}_median"] = float(np.median(group[key]))
        row["falls"] = int(group["fell"].sum())
        row["stuck"] = int(group["stuck"].sum())
        rows.append(row)
    return pd.DataFrame(rows)


#: The measures :func:`compare_planners` takes differences of.
COMPARED = (
    "max_abs_roll_deg",
    "max_abs_pitch_deg",
    "max_abs_roll_deg_1m",
    "max_abs_pitch_deg_1m",
)


def difference_interval(a, b, confidence: float = 0.95) -> tuple[float, float, float]:
    """``mean(a) - mean(b)`` and its Welch ``confidence`` interval (unequal variances; the
    Welch-Satterthwaite degrees of freedom). NaN bounds with fewer than two values on a side."""
    x = np.asarray([v for v in a if np.isfinite(v)], dtype=float)
    y = np.asarray([v for v in b if np.isfinite(v)], dtype=float)
    if x.size == 0 or y.size == 0:
        return math.nan, math.nan, math.nan
    diff = float(x.mean() - y.mean())
    if x.size < 2 or y.size < 2:
        return diff, math.nan, math.nan
    vx, vy = x.var(ddof=1) / x.size, y.var(ddof=1) / y.size
    se = math.sqrt(vx + vy)
    if se == 0:
        return diff, diff, diff
    dof = (vx + vy) ** 2 / (vx**2 / (x.size - 1) + vy**2 / (y.size - 1))
    half = float(stats.t.ppf(0.5 + confidence / 2, dof) * se)
    return diff, diff - half, diff + half


def compare_planners(runs: pd.DataFrame, against: str = "baseline") -> pd.DataFrame:
    """Per foot and planner other than ``against``: the difference of each :data:`COMPARED`
    measure's mean to ``against``'s on the same foot, with its 95 % Welch interval (negative:
    the planner tilts the base less)."""
    rows = []
    for foot, group in runs.groupby("foot", sort=False):
        reference = group[group["planner"] == against]
        if reference.empty:
            continue
        for planner, runs_of in group.groupby("planner", sort=False):
            if planner == against:
                continue
            row = {"foot": foot, "planner": planner, "against": against, "runs": len(runs_of)}
            for key in COMPARED:
                diff, low, high = difference_interval(runs_of[key], reference[key])
                row[f"{key}_difference"] = diff
                row[f"{key}_difference_ci95"] = [low, high]
            rows.append(row)
    return pd.DataFrame(rows)


def foothold_offsets(footholds: pd.DataFrame, field, start_x: float = 0.0) -> dict[str, float]:
    """How the planner moved the feet from their nominal footholds, over the steps whose nominal
    lies beyond ``start_x`` [m] (on the platform): the median distance [m], the share moved more
    than 3 cm, and the mean terrain height at the chosen foothold minus at the nominal [m]
    (negative: into hollows). ``footholds``: one walk's (or several walks') rows; ``field``: the
    terrain (:class:`~replicate.sim.world.Heightfield`)."""
    rows = footholds[footholds["nominal_x"] > start_x]
    if rows.empty:
        return {"median_distance_m": math.nan, "moved_share": math.nan, "height_change_m": math.nan}
    distance = np.hypot(
        rows["planned_x"] - rows["nominal_x"], rows["planned_y"] - rows["nominal_y"]
    )
    chosen = field.height_at(rows["planned_x"].to_numpy(), rows["planned_y"].to_numpy())
    nominal = field.height_at(rows["nominal_x"].to_numpy(), rows["nominal_y"].to_numpy())
    return {
        "median_distance_m": float(np.median(distance)),
        "moved_share": float((distance > MOVED).mean()),
        "height_change_m": float(np.mean(chosen - nominal)),
    }


#: The per-step measures of a run (``replicate.sim.steps``) that notebook 06 compares between
#: planners: per run, the mean over its steps on the platform, then ours minus the baseline.
#: ``moved_share`` is what the planner did (planned more than 3 cm from the nominal),
#: ``tracking_m`` what the controller missed (touchdown from the plan), apart.
STEP_MEASURES = (
    "j_e_touchdown",
    "slip_m",
    "tilt_residual_deg",
    "moved_planned_m",
    "moved_share",
    "tracking_m",
)
#: [m] a foothold planned farther than this from its nominal is "moved".
MOVED = 0.03


def step_means(footholds: pd.DataFrame, start_x: float = 0.0) -> dict[str, float]:
    """One run's per-step measures averaged over the steps whose nominal lies beyond
    ``start_x`` [m] (on the platform): mean ``j_e_touchdown`` [levels], ``slip_m`` [m] (the
    loaded stance's), ``tilt_residual_deg`` (the controller's stance's), ``moved_planned_m``
    [m] (planned from nominal), ``tracking_m`` [m] (touchdown from planned), and
    ``moved_share``, the share of footholds planned more than :data:`MOVED` from the nominal."""
    rows = footholds[footholds["nominal_x"] > start_x]
    if rows.empty:
        return dict.fromkeys(STEP_MEASURES, math.nan)
    out = {k: float(rows[k].mean()) for k in STEP_MEASURES if k != "moved_share"}
    return out | {"moved_share": float((rows["moved_planned_m"] > MOVED).mean())}


def compare_steps(per_run: pd.DataFrame, against: str = "baseline") -> pd.DataFrame:
    """Per foot, planner other than ``against`` and :data:`STEP_MEASURES` measure: the mean over
    runs, ``against``'s, and the difference with its 95 % Welch interval (runs as samples).
    ``per_run``: one row per run with ``foot``, ``planner`` and the measures
    (:func:`step_means`)."""
    rows = []
    for foot, group in per_run.groupby("foot", sort=False):
        reference = group[group["planner"] == against]
        for planner, ours in group[group["planner"] != against].groupby("planner", sort=False):
            for measure in STEP_MEASURES:
                diff, low, high = difference_interval(ours[measure], reference[measure])
                rows.append(
                    {
                        "foot": foot,
                        "planner": planner,
                        "measure": measure,
                        "ours": float(ours[measure].mean()),
                        against: float(reference[measure].mean()),
                        "difference": diff,
                        "low": low,
                        "high": high,
                    }
                )
    return pd.DataFrame(rows)


#: The footholds columns that identify a walk: where every foot was planned and came to stand.
WALK_COLUMNS = ("planned_x", "planned_y", "planned_z", "touchdown_x", "touchdown_y", "touchdown_z")


def walk_digest(footholds: pd.DataFrame) -> str:
    """A walk's identity: SHA-256 (16 hex digits) of its :data:`WALK_COLUMNS` rounded to 0.1 mm
    (the walk is deterministic, so two walks that planned every foot alike are the same walk;
    the rounding drops the last bits a CSV round trip may change). Timing columns are left out."""
    if footholds.empty:
        return hashlib.sha256(b"").hexdigest()[:16]
    values = np.round(footholds[list(WALK_COLUMNS)].to_numpy(dtype=float), 4)
    return hashlib.sha256(np.ascontiguousarray(values + 0.0).tobytes()).hexdigest()[:16]
