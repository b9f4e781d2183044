"""What the grip study shows (issue 41, item 5; notebook 08): walks on platform v3 at alpha_d 35
with the foot-terrain friction mu in {0.3, 0.4, 0.8}, and flat-ground baseline controls.

Per arm (mu, foot, planner): the runs that crossed, fell (with their causes) or got stuck with
exact binomial intervals (:func:`arm_outcomes`), and the mean of each measure with its 95 %
interval, the flat-ground controls' too (:func:`arm_measures`); each foot-aware planner's mean
max |roll| and |pitch| (smoothed as in Figs. 11 and 14, and raw), mean stance slip and fall
rate minus the baseline's, with 95 % Welch intervals over runs (:func:`planner_differences`);
and per arm the partial Spearman correlation of a step's stance slip with the walking foot's
``a_e J_e`` at touchdown given the terrain's slope there (:func:`slip_given_slope`), with a 95 %
bootstrap interval over runs (steps of one walk are not independent).

The touchdown slope (:func:`touchdown_slopes`) is the tilt of the least-squares plane through
the true terrain (the run's layout, 1 cm heightfield, bilinear) on a :data:`SLOPE_GRID` grid of
:data:`SLOPE_SPACING` around the touchdown point: a 4 cm square, about the ball's contact patch
and under the sole's centre.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.stats import rankdata, spearmanr

from replicate.sim.metrics import difference_interval, mean_interval
from replicate.sim.world import PLATFORM_START, Heightfield, platform
from replicate.study.analysis import outcome_rates

__all__ = [
    "DIFFERENCE_MEASURES",
    "SLOPE_GRID",
    "SLOPE_SPACING",
    "TILT_MEASURES",
    "arm_measures",
    "arm_outcomes",
    "partial_spearman",
    "planner_differences",
    "slip_given_slope",
    "step_table",
    "touchdown_slopes",
]

#: (column of the study table, label) of each measure compared with the baseline.
DIFFERENCE_MEASURES = (
    ("max_abs_roll_deg", "max |roll| [deg] (smoothed)"),
    ("max_abs_pitch_deg", "max |pitch| [deg] (smoothed)"),
    ("max_abs_roll_deg_raw", "max |roll| [deg] (raw)"),
    ("max_abs_pitch_deg_raw", "max |pitch| [deg] (raw)"),
    ("step_slip_m", "mean stance slip [m]"),
    ("fell_share", "fell (share of runs)"),
)

#: The measures :func:`planner_differences` takes over the runs that neither fell nor got stuck:
#: a fall's max tilt is the fall's (tens of degrees), and falls are counted as a share.
TILT_MEASURES = frozenset(m for m, _ in DIFFERENCE_MEASURES if m.startswith("max_abs_"))
#: Points per side and spacing [m] of the touchdown-slope plane fit.
SLOPE_GRID = 5
SLOPE_SPACING = 0.01
#: Bootstrap resamples of an interval.
RESAMPLES = 1000


def _terrain(table: pd.DataFrame) -> pd.Series:
    """Each row's terrain (``platform`` for rows written before the column existed)."""
    return table.get("terrain", pd.Series("platform", index=table.index)).fillna("platform")


def _platform_rows(table: pd.DataFrame) -> pd.DataFrame:
    return table[_terrain(table) == "platform"]


def arm_outcomes(table: pd.DataFrame) -> pd.DataFrame:
    """Per terrain, mu, foot and planner: :func:`~replicate.study.analysis.outcome_rates`
    (crossed, fell, stuck with exact 95 % intervals, the stops per cause, Fisher's test of not
    crossing against the baseline of the same mu and terrain)."""
    rows = []
    for (where, mu), group in table.assign(terrain=_terrain(table)).groupby(
        ["terrain", "friction"]
    ):
        rates = outcome_rates(group)
        rows.append(rates.assign(terrain=where, friction=float(mu)))
    if not rows:
        return pd.DataFrame()
    out = pd.concat(rows, ignore_index=True)
    front = ["terrain", "friction", "foot", "planner"]
    return out[front + [c for c in out.columns if c not in front and c != "alpha_d"]]


def arm_measures(table: pd.DataFrame) -> pd.DataFrame:
    """Per terrain, mu, foot and planner (the flat-ground controls included): the runs and the
    mean of each :data:`DIFFERENCE_MEASURES` measure over them with its 95 % Student-t interval
    (``_low``, ``_high``; NaN with one run)."""
    runs = table.assign(terrain=_terrain(table), fell_share=lambda t: t["fell"].astype(float))
    rows = []
    keys = ["terrain", "friction", "foot", "planner"]
    for (where, mu, foot, planner), arm in runs.groupby(keys):
        row = {"terrain": where, "friction": float(mu), "foot": foot, "planner": planner}
        row["runs"] = len(arm)
        for measure, _ in DIFFERENCE_MEASURES:
            mean, low, high = mean_interval(arm[measure])
            row |= {measure: mean, f"{measure}_low": low, f"{measure}_high": high}
        rows.append(row)
    return pd.DataFrame(rows)


def planner_differences(table: pd.DataFrame) -> pd.DataFrame:
    """Per mu, foot, foot-aware planner and :data:`DIFFERENCE_MEASURES` measure, on the
    platform: the planner's mean minus the baseline's at the same mu, with its 95 % Welch
    interval (negative: the planner tilts, slips or falls less); the tilt measures
    (:data:`TILT_MEASURES`) over the runs that neither fell nor got stuck, the slip and the share
    that fell over every run. ``runs`` and ``baseline_runs``: the runs each difference used."""
    runs = _platform_rows(table).assign(
        fell_share=lambda t: t["fell"].astype(float),
        walked=lambda t: ~(t["fell"].astype(bool) | t["stuck"].astype(bool)),
    )
    rows = []
    for (mu, foot), group in runs.groupby(["friction", "foot"]):
        baseline = group[group["planner"] == "baseline"]
        for planner, arm in group[group["planner"] != "baseline"].groupby("planner"):
            for measure, _ in DIFFERENCE_MEASURES:
                a, b = arm, baseline
                if measure in TILT_MEASURES:
                    a, b = arm[arm["walked"]], baseline[baseline["walked"]]
                diff, low, high = difference_interval(a[measure], b[measure])
                rows.append(
                    {
                        "friction": float(mu),
                        "foot": foot,
                        "planner": planner,
                        "measure": measure,
                        "runs": len(a),
                        "baseline_runs": len(b),
                        "difference": diff,
                        "low": low,
                        "high": high,
                    }
                )
    return pd.DataFrame(rows)


def touchdown_slopes(field: Heightfield, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The terrain's slope [deg] at each touchdown ``(x, y)``: the tilt of the least-squares
    plane through :data:`SLOPE_GRID` x :data:`SLOPE_GRID` points :data:`SLOPE_SPACING` apart
    centred on it (one solve for every point: the design matrix is the same)."""
    offsets = (np.arange(SLOPE_GRID) - (SLOPE_GRID - 1) / 2) * SLOPE_SPACING
    u, v = (a.ravel() for a in np.meshgrid(offsets, offsets, indexing="ij"))
    design = np.column_stack([np.ones_like(u), u, v])
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    heights = field.height_at(x[:, None] + u[None], y[:, None] + v[None])  # (n, points)
    coefficients, *_ = np.linalg.lstsq(design, heights.T, rcond=None)  # (3, n)
    gradient = np.hypot(coefficients[1], coefficients[2])
    return np.degrees(np.arctan(gradient))


def _residual_ranks(values: np.ndarray, given: np.ndarray) -> np.ndarray:
    """Ranks of ``values`` less their least-squares line on the ranks of ``given``."""
    r, g = rankdata(values), rankdata(given)
    design = np.column_stack([np.ones_like(g), g])
    coefficients, *_ = np.linalg.lstsq(design, r, rcond=None)
    return r - design @ coefficients


def partial_spearman(x: np.ndarray, y: np.ndarray, given: np.ndarray) -> float:
    """Spearman's partial correlation of ``x`` and ``y`` given ``given``: the Pearson
    correlation of their ranks' residuals on the ranks of ``given``; NaN with fewer than 4
    points or a constant residual."""
    x, y, given = (np.asarray(a, dtype=float) for a in (x, y, given))
    keep = np.isfinite(x) & np.isfinite(y) & np.isfinite(given)
    if keep.sum() < 4:
        return math.nan
    rx = _residual_ranks(x[keep], given[keep])
    ry = _residual_ranks(y[keep], given[keep])
    den = math.sqrt(float((rx**2).sum() * (ry**2).sum()))
    return float((rx * ry).sum() / den) if den > 0 else math.nan


def step_table(footholds: dict[str, pd.DataFrame], table: pd.DataFrame) -> pd.DataFrame:
    """The platform runs' steps past :data:`PLATFORM_START` with their run's arm, stance slip,
    ``a_e J_e`` at touchdown and touchdown slope (:func:`touchdown_slopes` on the run's layout);
    ``footholds``: stem -> that run's footholds table."""
    parts = []
    fields: dict[int, Heightfield] = {}
    for row in _platform_rows(table).itertuples(index=False):
        steps = footholds.get(row.stem)
        if steps is None or not len(steps):
            continue
        steps = steps[steps["touchdown_x"] >= PLATFORM_START]
        seed = int(row.terrain_seed)
        if seed not in fields:
            fields[seed] = platform(seed)
        field = fields[seed]
        slopes = touchdown_slopes(field, steps["touchdown_x"], steps["touchdown_y"])
        parts.append(
            pd.DataFrame(
                {
                    "stem": row.stem,
                    "friction": float(row.friction),
                    "foot": row.foot,
                    "planner": row.planner,
                    "slip_m": steps["slip_m"].to_numpy(float),
                    "j_e_touchdown": steps["j_e_touchdown"].to_numpy(float),
                    "slope_deg": slopes,
                }
            )
        )
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def slip_given_slope(steps: pd.DataFrame, seed: int = 0, resamples: int = RESAMPLES):
    """Per mu, foot and planner: the steps and runs, the partial Spearman correlation of stance
    slip with ``a_e J_e`` at touchdown given the touchdown slope (:func:`partial_spearman`), the
    plain Spearman of slip with slope, and the partial correlation's 95 % percentile-bootstrap
    interval over runs (whole walks resampled)."""
    rng = np.random.default_rng(seed)
    rows = []
    for (mu, foot, planner), arm in steps.groupby(["friction", "foot", "planner"]):
        values = arm[["slip_m", "j_e_touchdown", "slope_deg"]].to_numpy(float)
        runs = [np.flatnonzero(arm["stem"].to_numpy() == s) for s in dict.fromkeys(arm["stem"])]
        rho = partial_spearman(*values.T)
        boot = []
        if math.isfinite(rho) and len(runs) > 1:
            for _ in range(resamples):
                pick = np.concatenate([runs[k] for k in rng.integers(0, len(runs), len(runs))])
                boot.append(partial_spearman(*values[pick].T))
        boot = np.array([b for b in boot if math.isfinite(b)])
        low, high = np.percentile(boot, [2.5, 97.5]) if len(boot) else (math.nan, math.nan)
        finite = np.isfinite(values[:, [0, 2]]).all(axis=1)
        slope_rho = (
            float(spearmanr(values[finite, 0], values[finite, 2]).statistic)
            if finite.sum() >= 3
            else math.nan
        )
        rows.append(
            {
                "friction": float(mu),
                "foot": foot,
                "planner": planner,
                "runs": len(runs),
                "steps": int(arm["slip_m"].notna().sum()),
                "partial_rho": rho,
                "partial_rho_low": float(low),
                "partial_rho_high": float(high),
                "slope_rho": slope_rho,
            }
        )
    return pd.DataFrame(rows)
