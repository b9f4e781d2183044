"""How results are written as text: values with their 95 % intervals, the per-step and study
measures' formats, and markdown tables."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from replicate.paper import PLATFORM

__all__ = [
    "EPOCH_KEYS",
    "FEET",
    "PLANNERS",
    "PRIMARY_ALPHA_D",
    "STEP_REPORT",
    "STUDY_TRENDS",
    "at_alpha_d",
    "cells_or_not_run",
    "crossed_text",
    "diff_text",
    "difference_key",
    "differences_text",
    "interval_text",
    "markdown_table",
    "oracle_differences",
    "paper_difference",
    "pitch_roll_text",
    "platform_key",
    "primary_detectable",
    "row_epochs",
    "slope_text",
    "split_metrics",
    "step_report",
    "step_text",
    "steps_text",
    "study_planners",
    "tradeoff_text",
    "trend_row",
    "with_ci",
    "with_interval",
]


def with_interval(value: float, interval, spec: str) -> str:
    """``value`` formatted by ``spec`` with its ``[low, high]`` (only the value when the
    interval is None or NaN: a single run)."""
    low, high = interval
    if low is None or high is None or low != low:
        return f"{value:{spec}}"
    return f"{value:{spec}} [{low:{spec}}, {high:{spec}}]"


def with_ci(row: dict[str, Any], key: str, digits: int = 2) -> str:
    return with_interval(row[key], row[f"{key}_ci95"], f".{digits}f")


def split_metrics(m: dict[str, float]) -> str:
    border = m.get("border_error_share")  # results before issue 27 lack it
    return (
        f"{m['feasible_accuracy']:.3f}, {m['feasible_rmse']:.2f}; {m['infeasible_recall']:.3f}, "
        f"{m['infeasible_precision']:.3f}, {m['infeasible_as_cheap']:.3f}"
        + (f"; border {border:.0%} of the squared error" if border is not None else "")
    )


def platform_key(foot: str, planner: str) -> str:
    return f"06_platform_runs.platform.summary.foot={foot}&planner={planner}"


def paper_difference(foot: str) -> str:
    ours, base = PLATFORM[foot]["ours"], PLATFORM[foot]["baseline"]
    return (
        f"{ours['pitch'] - base['pitch']:+.2f}, {ours['roll'] - base['roll']:+.2f} "
        "(one run each, real robot)"
    )


def difference_key(foot: str, planner: str = "cnn") -> str:
    return f"06_platform_runs.platform.differences.foot={foot}&planner={planner}"


def diff_text(row: dict[str, Any], key: str) -> str:
    return with_interval(row[f"{key}_difference"], row[f"{key}_difference_ci95"], "+.2f")


def differences_text(row: dict[str, Any]) -> str:
    return (
        f"whole run: pitch {diff_text(row, 'max_abs_pitch_deg')}, "
        f"roll {diff_text(row, 'max_abs_roll_deg')}; first 1 m: pitch "
        f"{diff_text(row, 'max_abs_pitch_deg_1m')}, roll {diff_text(row, 'max_abs_roll_deg_1m')}"
    )


#: The per-step measures README and results.md compare (notebook 06's ``platform.steps``), with
#: their units and how many digits.
STEP_REPORT = (
    ("j_e_touchdown", "J_e at touchdown [levels]", 2),
    ("slip_m", "stance slip [cm]", 2),
    ("tilt_residual_deg", "tilt residual [deg]", 2),
    ("moved_share", "footholds planned > 3 cm from the nominal", 2),
    ("tracking_m", "touchdown from the plan [cm]", 2),
)


def step_text(rows: list[dict[str, Any]], foot: str, planner: str, measure: str) -> str:
    """``planner`` minus the baseline for ``foot`` in ``measure`` with its 95 % interval
    (slips in cm)."""
    scale = 100.0 if measure in ("slip_m", "tracking_m") else 1.0
    for row in rows:
        if (row["foot"], row["planner"], row["measure"]) == (foot, planner, measure):
            if row["difference"] is None:  # no step measured on a side (a short smoke walk)
                return "n/a"
            digits = dict((m, d) for m, _, d in STEP_REPORT)[measure]
            low, high = row["low"], row["high"]
            return with_interval(
                row["difference"] * scale,
                (None if low is None else low * scale, None if high is None else high * scale),
                f"+.{digits}f",
            )
    if not any(row["measure"] == measure for row in rows):
        return "n/a"  # a run of code that did not measure it (before issue 37: tracking)
    raise KeyError(f"platform.steps foot={foot}&planner={planner}&measure={measure}")


def step_report(rows: list[dict[str, Any]]) -> tuple[tuple[str, str, int], ...]:
    """:data:`STEP_REPORT` with the labels of what ``rows`` measured: a run without
    ``tracking_m`` rows is of the code before issue 37, which counted ``moved_share`` from the
    touchdown (the planner's move and the controller's miss together), the slip to lift-off
    (the unloading in it) and the tilt residual against the newest touchdowns' plane."""
    if any(row["measure"] == "tracking_m" for row in rows):
        return STEP_REPORT
    legacy = {
        "slip_m": "stance slip, to lift-off [cm]",
        "tilt_residual_deg": "tilt residual, newest touchdowns [deg]",
        "moved_share": "footholds moved > 3 cm (touchdown from the nominal)",
    }
    return tuple((m, legacy.get(m, label), d) for m, label, d in STEP_REPORT)


def steps_text(rows: list[dict[str, Any]], foot: str) -> str:
    """Every :data:`STEP_REPORT` measure of ``foot``, for the planners the run had."""
    planners = [p for p in ("cnn", "oracle") if any(r["planner"] == p for r in rows)]
    names = {"cnn": "CNN", "oracle": "oracle"}
    return "; ".join(
        f"{label.split(' [')[0]} "
        + ", ".join(f"{names[p]} {step_text(rows, foot, p, m)}" for p in planners)
        for m, label, _ in step_report(rows)
        if any(r["measure"] == m for r in rows)
    )


def oracle_differences(rows: list[dict[str, Any]]) -> str:
    """The oracle's rows of ``platform.differences``, per foot (none when it did not walk)."""
    oracle = [r for r in rows if r["planner"] == "oracle"]
    if not oracle:
        return "the profile walks no oracle"
    return "; ".join(f"{r['foot']}: {differences_text(r)}" for r in oracle)


def tradeoff_text(rows: list[dict[str, Any]]) -> str:
    cnn = sorted((r for r in rows if r["planner"] == "cnn"), key=lambda r: r["alpha_d"])
    out = []
    for foot in dict.fromkeys(r["foot"] for r in cnn):
        points = [r for r in cnn if r["foot"] == foot]
        out.append(
            f"{foot}: "
            + ", ".join(
                f"{r['alpha_d']:g}: {max(r['max_abs_roll_deg'], r['max_abs_pitch_deg']):.1f} deg "
                f"{r['mean_speed_mps']:.3f} m/s, {r['crossed']}/{r['runs']} crossed"
                for r in points
            )
        )
    return "; ".join(out)


#: What :func:`row_epochs` reads: the steps, the profile they ran with, the training rows.
EPOCH_KEYS = (
    "04_training.training.steps_run",
    "04_training.metadata.profile",
    "02_dataset_synthesis.dataset.rows.train",
)


def row_epochs(steps: int, profile: dict[str, Any], rows: int) -> float:
    """Epochs over the training rows (a patch with one foot, the paper's unit): the rows the
    steps covered (patches per batch x feet per patch each) over the dataset's rows."""
    return steps * profile["patches_per_batch"] * profile["feet_per_patch"] / rows


#: [classes per metre] the alpha_d whose detectable difference the summaries quote: the paper's.
PRIMARY_ALPHA_D = 35.0


def primary_detectable(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The detectable-difference rows at :data:`PRIMARY_ALPHA_D` (all rows of a table without
    alpha_d, as written before the difference was per alpha_d)."""
    if not any("alpha_d" in r for r in rows):
        return rows
    return [r for r in rows if r.get("alpha_d") == PRIMARY_ALPHA_D]


def at_alpha_d(rows: list[dict[str, Any]]) -> str:
    new = any("alpha_d" in r for r in rows)
    return f" (runs that crossed, alpha_d {PRIMARY_ALPHA_D:g})" if new else ""


#: (measure, label, format) of the study's trend rows: the paper's two sides of the trade-off
#: (the footholds' fit, the reference's pull), then tilt and speed.
STUDY_TRENDS = (
    ("step_j_e_touchdown", "J_e at touchdown [levels]", "+.2f"),
    ("step_moved_share", "share moved > 3 cm", "+.3f"),
    ("max_abs_roll_deg", "max abs. roll [deg]", "+.2f"),
    ("mean_speed_mps", "speed [m/s]", "+.4f"),
)


def slope_text(row: dict[str, Any], spec: str) -> str:
    """A trend's slope with its interval, or "n/a" when it has none (fewer than three runs or one
    alpha_d: NaN, stored as null)."""
    slope = row.get("slope")
    if slope is None or slope != slope:
        return "n/a"
    return with_interval(slope, (row.get("low"), row.get("high")), spec)


def study_planners(trend: list[dict[str, Any]]) -> list[str]:
    """The planners with a distance term that the study's trends cover, CNN first."""
    return [p for p in ("cnn", "oracle") if any(r["planner"] == p for r in trend)]


def trend_row(trend: list[dict[str, Any]], foot: str, planner: str, measure: str) -> dict:
    """A trend's row, or an empty one ("n/a") when the study's table lacks that measure."""
    rows = [r for r in trend if (r["foot"], r["planner"], r["measure"]) == (foot, planner, measure)]
    return rows[0] if rows else {"runs": 0}


def pitch_roll_text(row: dict[str, Any]) -> str:
    return (
        f"whole run: pitch {with_ci(row, 'max_abs_pitch_deg')}, "
        f"roll {with_ci(row, 'max_abs_roll_deg')} "
        f"(medians {row['max_abs_pitch_deg_median']:.2f}, {row['max_abs_roll_deg_median']:.2f}); "
        f"first 1 m: pitch {with_ci(row, 'max_abs_pitch_deg_1m')}, "
        f"roll {with_ci(row, 'max_abs_roll_deg_1m')} "
        f"({row['runs']} runs, {row['stuck']} stuck, {row['falls']} fell, "
        f"{row['travelled_m']:.2f} m travelled on average)"
    )


def interval_text(values: list[float | None]) -> str:
    """``value [low, high]``; "n/a" for an undefined value (NaN, written to JSON as null), the
    value alone when its interval is undefined."""
    v, lo, hi = (float("nan") if x is None else float(x) for x in values)
    if v != v:
        return "n/a"
    return f"{v:.2f} [{lo:.2f}, {hi:.2f}]" if lo == lo and hi == hi else f"{v:.2f}"


FEET = ("ball", "flat", "soft")


PLANNERS = {"cnn": "ours (CNN)", "oracle": "exact oracle", "baseline": "baseline"}


def cells_or_not_run(render: Callable[[], list[str]], width: int) -> list[str]:
    """``render()``'s cells, or "not run" in every cell when a key it reads is absent."""
    try:
        return render()
    except KeyError:
        return ["not run"] * width


def markdown_table(header: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "| " + " | ".join("---" for _ in header) + " |",
        *("| " + " | ".join(row) + " |" for row in rows),
    ]


def crossed_text(row: dict[str, Any]) -> str:
    crossed = row["runs"] - row["stuck"] - row["falls"]
    notes = [f"{row[k]} {w}" for k, w in (("stuck", "stuck"), ("falls", "fell")) if row[k]]
    return f"{crossed} of {row['runs']}" + (f" ({', '.join(notes)})" if notes else "")
