"""What the alpha_d study shows (notebook 07): per foot, planner and alpha_d, the mean of each
measure over the runs with its 95 % interval; the baseline (no distance term) as one band per
foot; and the smallest difference in a mean the study can detect at 80 % power.

The paper names the trade-off (Sec. IV-A: "by increasing alpha_d the robot tends to follow the
reference pose more accurately, and by decreasing alpha_d the robot neglects the reference pose
and focuses on selecting high-grip footholds") and never measures it; these are its measures:
max |roll| and |pitch| (moving average over distance, as in Figs. 11 and 14), the mean analytic
J_e of the walking foot at touchdown, stance slip, the share of footholds moved more than 3 cm
from the nominal, mean speed, and the runs that crossed, got stuck or fell.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import optimize, stats

from replicate.sim.metrics import mean_interval

#: (column of the study table, label) of each measure with an interval.
MEASURES = (
    ("max_abs_roll_deg", "max |roll| [deg]"),
    ("max_abs_pitch_deg", "max |pitch| [deg]"),
    ("step_j_e_touchdown", "mean J_e at touchdown [levels]"),
    ("step_slip_m", "mean stance slip [m]"),
    ("step_moved_share", "footholds moved > 3 cm"),
    ("mean_speed_mps", "mean speed [m/s]"),
)


def _outcomes(group: pd.DataFrame) -> dict[str, int]:
    return {
        "runs": len(group),
        "crossed": int(group["crossed"].astype(bool).sum()),
        "stuck": int(group["stuck"].astype(bool).sum()),
        "fell": int(group["fell"].astype(bool).sum()),
    }


def _measures(group: pd.DataFrame) -> dict[str, float]:
    out = {}
    for key, _ in MEASURES:
        mean, low, high = mean_interval(group[key]) if key in group else (math.nan,) * 3
        out |= {key: mean, f"{key}_low": low, f"{key}_high": high}
    return out


def alpha_d_summary(table: pd.DataFrame) -> pd.DataFrame:
    """One row per (foot, planner, alpha_d) of the planners with a distance term, and one per
    foot for the baseline (``alpha_d`` NaN: it has none), with :func:`_outcomes` and each
    :data:`MEASURES` mean and 95 % interval (``<measure>_low``, ``<measure>_high``)."""
    if table.empty:
        return pd.DataFrame()
    rows = []
    aware = table[table["planner"] != "baseline"]
    for (foot, planner, alpha_d), group in aware.groupby(["foot", "planner", "alpha_d"]):
        rows.append(
            {"foot": foot, "planner": planner, "alpha_d": float(alpha_d)}
            | _outcomes(group)
            | _measures(group)
        )
    for foot, group in table[table["planner"] == "baseline"].groupby("foot"):
        rows.append(
            {"foot": foot, "planner": "baseline", "alpha_d": math.nan}
            | _outcomes(group)
            | _measures(group)
        )
    return pd.DataFrame(rows).sort_values(["foot", "planner", "alpha_d"], ignore_index=True)


def detectable_difference(
    table: pd.DataFrame,
    measure: str = "max_abs_roll_deg",
    power: float = 0.8,
    alpha: float = 0.05,
) -> pd.DataFrame:
    """Per foot: the smallest difference in the mean of ``measure`` between two arms of the
    study (a planner at one alpha_d, or the baseline) that a two-sided two-sample t test at level
    ``alpha`` detects with probability ``power``, from the measured spread.

    The spread is the pooled within-arm standard deviation over the foot's arms (every arm's
    deviations from its own mean); an arm has ``n`` runs (the median arm size). The difference is
    exact for normal runs with that spread: the root of the noncentral t power
    (:func:`t_test_power`, ``df = 2 (n - 1)``) at ``power``."""
    rows = []
    for foot, runs in table.groupby("foot"):
        arms = runs.groupby(["planner", runs["alpha_d"].where(runs["planner"] != "baseline", -1)])
        sizes = arms[measure].count()
        squares = arms[measure].apply(lambda v: float(((v - v.mean()) ** 2).sum()))
        dof = int((sizes - 1).clip(lower=0).sum())
        n = int(sizes.median()) if len(sizes) else 0
        if dof < 1 or n < 2:
            rows.append(
                {
                    "foot": foot,
                    "measure": measure,
                    "runs_per_arm": n,
                    "pooled_sd": math.nan,
                    "detectable_difference": math.nan,
                }
            )
            continue
        sd = math.sqrt(float(squares.sum()) / dof)
        scale = sd * math.sqrt(2 / n)
        upper = 2 * (stats.norm.ppf(1 - alpha / 2) + stats.norm.ppf(power)) * scale
        while not t_test_power(upper / scale, 2 * (n - 1), alpha) >= power:  # few runs: heavy tails
            upper *= 2
        difference = optimize.brentq(
            lambda d, s=scale, df=2 * (n - 1): t_test_power(d / s, df, alpha) - power, 0.0, upper
        )
        rows.append(
            {
                "foot": foot,
                "measure": measure,
                "runs_per_arm": n,
                "pooled_sd": sd,
                "detectable_difference": float(difference),
            }
        )
    return pd.DataFrame(rows)


def t_test_power(effect: float, df: int, alpha: float = 0.05) -> float:
    """Power of the two-sided t test at level ``alpha`` with ``df`` degrees of freedom when the
    true difference is ``effect`` standard errors (the noncentral t distribution)."""
    critical = stats.t.ppf(1 - alpha / 2, df)
    upper = stats.nct.sf(critical, df, effect)
    if not np.isfinite(upper):  # scipy's tail is NaN far out at few degrees of freedom
        upper = 1.0 - stats.nct.cdf(critical, df, effect)
    lower = stats.nct.cdf(-critical, df, effect)
    return float(upper + (lower if np.isfinite(lower) else 0.0))


def against_baseline(table: pd.DataFrame, measure: str = "max_abs_roll_deg") -> pd.DataFrame:
    """Per foot, planner and alpha_d: the planner's mean of ``measure`` minus the baseline's,
    with its 95 % Welch interval (runs as samples)."""
    from replicate.sim.metrics import difference_interval

    rows = []
    for foot, runs in table.groupby("foot"):
        baseline = runs[runs["planner"] == "baseline"][measure]
        aware = runs[runs["planner"] != "baseline"]
        for (planner, alpha_d), group in aware.groupby(["planner", "alpha_d"]):
            diff, low, high = difference_interval(group[measure], baseline)
            rows.append(
                {
                    "foot": foot,
                    "planner": planner,
                    "alpha_d": float(alpha_d),
                    "measure": measure,
                    "difference": diff,
                    "low": low,
                    "high": high,
                }
            )
    return pd.DataFrame(rows)


def alpha_d_trend(table: pd.DataFrame, measure: str = "max_abs_roll_deg") -> pd.DataFrame:
    """Per foot and planner with a distance term: the least-squares slope of ``measure`` over
    the runs against ``log2(alpha_d)``, that is, the change of the measure per doubling of
    alpha_d, with its 95 % interval (Student t, ``n - 2`` degrees of freedom, runs as samples).

    One number for the trade-off the paper names, over every run of the six alpha_d values:
    a positive slope of ``step_j_e_touchdown`` says a larger alpha_d takes footholds that fit the
    foot worse; a negative slope of ``step_moved_share`` that it keeps closer to the nominals."""
    if measure not in table:
        return pd.DataFrame()
    rows = []
    aware = table[(table["planner"] != "baseline") & table[measure].notna()]
    for (foot, planner), group in aware.groupby(["foot", "planner"]):
        x = np.log2(group["alpha_d"].to_numpy(dtype=float))
        y = group[measure].to_numpy(dtype=float)
        row = {"foot": foot, "planner": planner, "measure": measure, "runs": len(y)}
        if len(y) < 3 or np.ptp(x) == 0:
            rows.append(row | {"slope": math.nan, "low": math.nan, "high": math.nan})
            continue
        fit = stats.linregress(x, y)
        half = stats.t.ppf(0.975, len(y) - 2) * fit.stderr
        rows.append(
            row | {"slope": float(fit.slope), "low": fit.slope - half, "high": fit.slope + half}
        )
    return pd.DataFrame(rows)
