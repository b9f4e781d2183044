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

from replicate.sim.causes import CAUSES
from replicate.sim.metrics import difference_interval, mean_interval

__all__ = [
    "MEASURES",
    "against_baseline",
    "alpha_d_summary",
    "alpha_d_trend",
    "binomial_interval",
    "detectable_difference",
    "distinct_runs",
    "outcome_rates",
    "t_test_power",
]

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


def distinct_runs(
    table: pd.DataFrame, within: tuple[str, ...] = ("foot", "planner")
) -> pd.DataFrame:
    """``table`` with each walk counted once: rows of the same ``within`` group and seed whose
    footholds are identical (``walk_digest``, :func:`replicate.sim.metrics.walk_digest`; no foot
    moved differently, so the deterministic walk is the same) are one sample, the row of the
    smallest alpha_d kept. A table without ``walk_digest`` is returned as it is."""
    if "walk_digest" not in table or table.empty:
        return table
    ordered = table.sort_values([*within, "seed", "alpha_d"], kind="stable")
    keep = ~ordered.duplicated([*within, "seed", "walk_digest"])
    return ordered[keep].sort_index()


def detectable_difference(
    table: pd.DataFrame,
    measure: str = "max_abs_roll_deg",
    power: float = 0.8,
    alpha: float = 0.05,
) -> pd.DataFrame:
    """Per foot and alpha_d: the smallest difference in the mean of ``measure`` between two arms
    at that alpha_d (a planner's, or the baseline's) that a two-sided two-sample t test at level
    ``alpha`` detects with probability ``power``, from the measured spread of the runs that
    crossed (a fall's or a stall's tilt is another population: falls are compared as rates,
    :func:`outcome_rates`).

    The spread is the pooled within-arm standard deviation over the arms at that alpha_d and
    the baseline (every arm's deviations from its own mean, each walk once,
    :func:`distinct_runs`); an arm has ``n`` runs (the median arm size). The difference is exact
    for normal runs with that spread: the root of the noncentral t power
    (:func:`t_test_power`, ``df = 2 (n - 1)``) at ``power``. A table without ``crossed`` uses
    every run."""
    table = distinct_runs(table, ("foot",))
    if "crossed" in table:
        table = table[table["crossed"].astype(bool)]
    rows = []
    for foot, runs in table.groupby("foot"):
        baseline = runs[runs["planner"] == "baseline"]
        aware = runs[runs["planner"] != "baseline"]
        for alpha_d in sorted(set(aware["alpha_d"])) or [math.nan]:
            arms = [group for _, group in aware[aware["alpha_d"] == alpha_d].groupby("planner")]
            arms += [baseline] if len(baseline) else []
            rows.append(
                {"foot": foot, "alpha_d": float(alpha_d), "measure": measure}
                | _detectable([a[measure].dropna() for a in arms], power, alpha)
            )
    return pd.DataFrame(rows)


def _detectable(arms: list[pd.Series], power: float, alpha: float) -> dict[str, float]:
    """Runs per arm, pooled sd and detectable difference of arms of runs
    (:func:`detectable_difference`)."""
    sizes = np.array([len(a) for a in arms], dtype=int)
    dof = int(np.clip(sizes - 1, 0, None).sum())
    n = int(np.median(sizes)) if len(sizes) else 0
    if dof < 1 or n < 2:
        return {"runs_per_arm": n, "pooled_sd": math.nan, "detectable_difference": math.nan}
    squares = sum(float(((a - a.mean()) ** 2).sum()) for a in arms if len(a))
    sd = math.sqrt(squares / dof)
    scale = sd * math.sqrt(2 / n)
    if scale == 0:
        return {"runs_per_arm": n, "pooled_sd": sd, "detectable_difference": 0.0}
    upper = 2 * (stats.norm.ppf(1 - alpha / 2) + stats.norm.ppf(power)) * scale
    while not t_test_power(upper / scale, 2 * (n - 1), alpha) >= power:  # few runs: heavy tails
        upper *= 2
    difference = optimize.brentq(
        lambda d, s=scale, df=2 * (n - 1): t_test_power(d / s, df, alpha) - power, 0.0, upper
    )
    return {"runs_per_arm": n, "pooled_sd": sd, "detectable_difference": float(difference)}


def binomial_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float, float]:
    """``k`` of ``n`` as a rate with its exact (Clopper-Pearson) ``confidence`` interval
    ``(rate, low, high)``; NaN for ``n = 0``."""
    if n == 0:
        return math.nan, math.nan, math.nan
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence, method="exact")
    return k / n, float(ci.low), float(ci.high)


def outcome_rates(table: pd.DataFrame) -> pd.DataFrame:
    """Per foot, planner and alpha_d (the baseline once per foot): the runs, and the share that
    fell, got stuck or did not cross, and (``ik_failed``, when the table has ``ik_failures``)
    the share with any IK failure (issue 37's reach criterion: any control tick at which a leg's
    target had no IK solution, in the walk or in the fall that ended it), each with its exact
    binomial 95 % interval (:func:`binomial_interval`), the falls and stalls counted per cause
    (``stop_cause``, when the table has it), and Fisher's exact test of the arm's non-crossing
    against the baseline's (``p_vs_baseline``: two-sided p)."""
    rows = []
    for foot, runs in table.groupby("foot"):
        baseline = runs[runs["planner"] == "baseline"]
        arms = [
            (planner, float(alpha_d), group)
            for (planner, alpha_d), group in runs[runs["planner"] != "baseline"].groupby(
                ["planner", "alpha_d"]
            )
        ]
        arms += [("baseline", math.nan, baseline)] if len(baseline) else []
        base_failed = int((~baseline["crossed"].astype(bool)).sum()) if len(baseline) else 0
        for planner, alpha_d, group in arms:
            n = len(group)
            row = {"foot": foot, "planner": planner, "alpha_d": alpha_d, "runs": n}
            outcomes = {
                "fell": group["fell"].astype(bool),
                "stuck": group["stuck"].astype(bool),
                "not_crossed": ~group["crossed"].astype(bool),
            }
            if "ik_failures" in group:
                outcomes["ik_failed"] = group["ik_failures"].fillna(0) > 0
            for name, flags in outcomes.items():
                rate, low, high = binomial_interval(int(flags.sum()), n)
                row |= {name: int(flags.sum()), f"{name}_rate": rate}
                row |= {f"{name}_low": low, f"{name}_high": high}
            if "stop_cause" in group:
                causes = group["stop_cause"].fillna("").astype(str)
                for cause in CAUSES:
                    row[f"cause_{cause}"] = int((causes == cause).sum())
            if planner != "baseline" and len(baseline):
                failed = int(outcomes["not_crossed"].sum())
                contingency = [[failed, n - failed], [base_failed, len(baseline) - base_failed]]
                row["p_vs_baseline"] = float(stats.fisher_exact(contingency).pvalue)
            else:
                row["p_vs_baseline"] = math.nan
            rows.append(row)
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

    One number for the trade-off the paper names, over every distinct walk of the six alpha_d
    values (:func:`distinct_runs`: ``runs`` counts them, ``duplicates`` the walks left out):
    a positive slope of ``step_j_e_touchdown`` says a larger alpha_d takes footholds that fit the
    foot worse; a negative slope of ``step_moved_share`` that it keeps closer to the nominals."""
    if measure not in table:
        return pd.DataFrame()
    rows = []
    aware = table[(table["planner"] != "baseline") & table[measure].notna()]
    for (foot, planner), every in aware.groupby(["foot", "planner"]):
        group = distinct_runs(every)
        x = np.log2(group["alpha_d"].to_numpy(dtype=float))
        y = group[measure].to_numpy(dtype=float)
        row = {"foot": foot, "planner": planner, "measure": measure, "runs": len(y)}
        row["duplicates"] = len(every) - len(group)
        if len(y) < 3 or np.ptp(x) == 0:
            rows.append(row | {"slope": math.nan, "low": math.nan, "high": math.nan})
            continue
        fit = stats.linregress(x, y)
        half = stats.t.ppf(0.975, len(y) - 2) * fit.stderr
        rows.append(
            row | {"slope": float(fit.slope), "low": fit.slope - half, "high": fit.slope + half}
        )
    return pd.DataFrame(rows)
