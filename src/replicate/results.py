"""``results.md``: one row per headline result of the paper, ours beside the paper's.

Every row names the ``results.json`` keys it reads (dotted paths), so a test can check that the
merged JSON holds all of them; a row whose notebook has not run shows "not run". The platform
rows summarise notebook 06's per-condition means with their 95 % intervals (Student t over seeds).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from replicate.claims import CLAIMS, claims_markers, render_safely
from replicate.grip_report import (
    GRIP_PROFILE,
    GRIP_ROWS,
    README_GRIP_BEGIN,
    README_GRIP_END,
    render_readme_grip,
)
from replicate.paper import (
    DATASET,
    FIG6_MAX_COST_SAMPLES,
    LATENCY_MS,
    PLATFORM,
    TABLE_I,
    TRAINING,
)
from replicate.paper import RESULTS as PAPER
from replicate.paths import figures_dir, project_root
from replicate.storage import atomic_write_bytes, read_json

__all__ = [
    "EPOCH_KEYS",
    "PRIMARY_ALPHA_D",
    "README",
    "README_BEGIN",
    "README_BLOCKS",
    "README_END",
    "README_PROFILE",
    "README_STUDY_BEGIN",
    "README_STUDY_END",
    "README_STUDY_PROFILE",
    "RESULTS_MD",
    "ROWS",
    "SHARED_PROVENANCE",
    "STEP_REPORT",
    "STUDY_TRENDS",
    "Row",
    "lookup",
    "ours",
    "provenance_problems",
    "readme_block",
    "readme_blocks",
    "refresh_readme",
    "render_readme_study",
    "render_readme_summary",
    "render_results",
    "report_keys",
    "sections",
    "stale_readme_blocks",
    "step_report",
    "write_results_md",
]

RESULTS_MD = "results.md"


@dataclass(frozen=True)
class Row:
    """A results-table row: ``render`` turns the values at ``keys`` into our value's text."""

    what: str
    keys: tuple[str, ...]
    render: Callable[..., str]
    paper: str
    note: str


def ours(row: Row, results: dict[str, Any]) -> str:
    """A row's value rendered from ``results``, or ``"not run"`` when a key is missing."""
    try:
        return row.render(*(lookup(results, key) for key in row.keys))
    except KeyError:
        return "not run"


def lookup(results: dict[str, Any], key: str) -> Any:
    """The value at a dotted path (``"05_rmse_heatmap.network.test.rmse"``); KeyError if absent.
    List elements are selected by ``field=value[&field=value]`` segments
    (``platform.summary.foot=ball&planner=cnn``)."""
    value: Any = results
    for part in key.split("."):
        if isinstance(value, list) and "=" in part:  # select by fields: foot=ball&planner=cnn
            conditions = dict(p.split("=", 1) for p in part.split("&"))
            matches = [v for v in value if all(str(v.get(k)) == w for k, w in conditions.items())]
            if not matches:
                raise KeyError(key)
            value = matches[0]
        else:
            if not isinstance(value, dict) or part not in value:
                raise KeyError(key)
            value = value[part]
    return value


def _with_interval(value: float, interval, spec: str) -> str:
    """``value`` formatted by ``spec`` with its ``[low, high]`` (only the value when the
    interval is None or NaN: a single run)."""
    low, high = interval
    if low is None or high is None or low != low:
        return f"{value:{spec}}"
    return f"{value:{spec}} [{low:{spec}}, {high:{spec}}]"


def _ci(row: dict[str, Any], key: str, digits: int = 2) -> str:
    return _with_interval(row[key], row[f"{key}_ci95"], f".{digits}f")


def _split(m: dict[str, float]) -> str:
    border = m.get("border_error_share")  # results before issue 27 lack it
    return (
        f"{m['feasible_accuracy']:.3f}, {m['feasible_rmse']:.2f}; {m['infeasible_recall']:.3f}, "
        f"{m['infeasible_precision']:.3f}, {m['infeasible_as_cheap']:.3f}"
        + (f"; border {border:.0%} of the squared error" if border is not None else "")
    )


def _platform(foot: str, planner: str) -> str:
    return f"06_platform_runs.platform.summary.foot={foot}&planner={planner}"


def _paper_difference(foot: str) -> str:
    ours, base = PLATFORM[foot]["ours"], PLATFORM[foot]["baseline"]
    return (
        f"{ours['pitch'] - base['pitch']:+.2f}, {ours['roll'] - base['roll']:+.2f} "
        "(one run each, real robot)"
    )


def _difference(foot: str, planner: str = "cnn") -> str:
    return f"06_platform_runs.platform.differences.foot={foot}&planner={planner}"


def _diff(row: dict[str, Any], key: str) -> str:
    return _with_interval(row[f"{key}_difference"], row[f"{key}_difference_ci95"], "+.2f")


def _differences(row: dict[str, Any]) -> str:
    return (
        f"whole run: pitch {_diff(row, 'max_abs_pitch_deg')}, "
        f"roll {_diff(row, 'max_abs_roll_deg')}; first 1 m: pitch "
        f"{_diff(row, 'max_abs_pitch_deg_1m')}, roll {_diff(row, 'max_abs_roll_deg_1m')}"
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


def _step(rows: list[dict[str, Any]], foot: str, planner: str, measure: str) -> str:
    """``planner`` minus the baseline for ``foot`` in ``measure`` with its 95 % interval
    (slips in cm)."""
    scale = 100.0 if measure in ("slip_m", "tracking_m") else 1.0
    for row in rows:
        if (row["foot"], row["planner"], row["measure"]) == (foot, planner, measure):
            if row["difference"] is None:  # no step measured on a side (a short smoke walk)
                return "n/a"
            digits = dict((m, d) for m, _, d in STEP_REPORT)[measure]
            low, high = row["low"], row["high"]
            return _with_interval(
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


def _steps(rows: list[dict[str, Any]], foot: str) -> str:
    """Every :data:`STEP_REPORT` measure of ``foot``, for the planners the run had."""
    planners = [p for p in ("cnn", "oracle") if any(r["planner"] == p for r in rows)]
    names = {"cnn": "CNN", "oracle": "oracle"}
    return "; ".join(
        f"{label.split(' [')[0]} "
        + ", ".join(f"{names[p]} {_step(rows, foot, p, m)}" for p in planners)
        for m, label, _ in step_report(rows)
        if any(r["measure"] == m for r in rows)
    )


def _oracle_differences(rows: list[dict[str, Any]]) -> str:
    """The oracle's rows of ``platform.differences``, per foot (none when it did not walk)."""
    oracle = [r for r in rows if r["planner"] == "oracle"]
    if not oracle:
        return "the profile walks no oracle"
    return "; ".join(f"{r['foot']}: {_differences(r)}" for r in oracle)


def _tradeoff(rows: list[dict[str, Any]]) -> str:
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


#: What :func:`_row_epochs` reads: the steps, the profile they ran with, the training rows.
EPOCH_KEYS = (
    "04_training.training.steps_run",
    "04_training.metadata.profile",
    "02_dataset_synthesis.dataset.rows.train",
)


def _row_epochs(steps: int, profile: dict[str, Any], rows: int) -> float:
    """Epochs over the training rows (a patch with one foot, the paper's unit): the rows the
    steps covered (patches per batch x feet per patch each) over the dataset's rows."""
    return steps * profile["patches_per_batch"] * profile["feet_per_patch"] / rows


def _study(study: dict[str, Any]) -> str:
    """Notebook 07's study: walks committed of those planned, and per foot the smallest
    difference in mean max |roll| it detects at 80 % power."""
    out = f"{study['walks']} of {study['walks_planned']} walks"
    if study.get("drawn_stale"):
        out += " (stale: walked by an earlier simulation; `make study` reruns them)"
    detectable = [
        r
        for r in _primary_detectable(study["detectable_max_abs_roll_deg"])
        if r["detectable_difference"] is not None
    ]
    if not detectable:
        return out + "; too few runs per arm for a detectable difference"
    return (
        out
        + "; detectable difference in mean max abs. roll at 80 % power"
        + f"{_at_alpha_d(detectable)}: "
        + ", ".join(
            f"{r['foot']} {r['detectable_difference']:.2f} deg ({r['runs_per_arm']} runs per arm)"
            for r in detectable
        )
    )


#: [classes per metre] the alpha_d whose detectable difference the summaries quote: the paper's.
PRIMARY_ALPHA_D = 35.0


def _primary_detectable(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The detectable-difference rows at :data:`PRIMARY_ALPHA_D` (all rows of a table without
    alpha_d, as written before the difference was per alpha_d)."""
    if not any("alpha_d" in r for r in rows):
        return rows
    return [r for r in rows if r.get("alpha_d") == PRIMARY_ALPHA_D]


def _at_alpha_d(rows: list[dict[str, Any]]) -> str:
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


def _slope(row: dict[str, Any], spec: str) -> str:
    """A trend's slope with its interval, or "n/a" when it has none (fewer than three runs or one
    alpha_d: NaN, stored as null)."""
    slope = row.get("slope")
    if slope is None or slope != slope:
        return "n/a"
    return _with_interval(slope, (row.get("low"), row.get("high")), spec)


def _study_planners(trend: list[dict[str, Any]]) -> list[str]:
    """The planners with a distance term that the study's trends cover, CNN first."""
    return [p for p in ("cnn", "oracle") if any(r["planner"] == p for r in trend)]


def _trend_row(trend: list[dict[str, Any]], foot: str, planner: str, measure: str) -> dict:
    """A trend's row, or an empty one ("n/a") when the study's table lacks that measure."""
    rows = [r for r in trend if (r["foot"], r["planner"], r["measure"]) == (foot, planner, measure)]
    return rows[0] if rows else {"runs": 0}


def _study_trend(foot: str) -> Callable[[list[dict[str, Any]]], str]:
    """Notebook 07's slopes per doubling of alpha_d of one foot, CNN then oracle."""

    def render(trend: list[dict[str, Any]]) -> str:
        parts = []
        for planner in _study_planners(trend):
            cells, runs = [], 0
            for measure, label, spec in STUDY_TRENDS:
                r = _trend_row(trend, foot, planner, measure)
                runs = max(runs, r["runs"])
                cells.append(f"{label} {_slope(r, spec) if r['runs'] else 'n/a'}")
            parts.append(f"{_PLANNERS[planner]} ({runs} runs): " + ", ".join(cells))
        if not parts:
            raise KeyError(f"{foot}: no trend")
        return "; ".join(parts)

    return render


def _pitch_roll(row: dict[str, Any]) -> str:
    return (
        f"whole run: pitch {_ci(row, 'max_abs_pitch_deg')}, roll {_ci(row, 'max_abs_roll_deg')} "
        f"(medians {row['max_abs_pitch_deg_median']:.2f}, {row['max_abs_roll_deg_median']:.2f}); "
        f"first 1 m: pitch {_ci(row, 'max_abs_pitch_deg_1m')}, "
        f"roll {_ci(row, 'max_abs_roll_deg_1m')} "
        f"({row['runs']} runs, {row['stuck']} stuck, {row['falls']} fell, "
        f"{row['travelled_m']:.2f} m travelled on average)"
    )


def _interval(values: list[float | None]) -> str:
    """``value [low, high]``; "n/a" for an undefined value (NaN, written to JSON as null), the
    value alone when its interval is undefined."""
    v, lo, hi = (float("nan") if x is None else float(x) for x in values)
    if v != v:
        return "n/a"
    return f"{v:.2f} [{lo:.2f}, {hi:.2f}]" if lo == lo and hi == hi else f"{v:.2f}"


def _contrast(*measures: str) -> Callable[[dict[str, Any]], str]:
    """Notebook 05's CNN-against-oracle numbers of one cost rule (issue 38): per set of maps
    and foot, each measure's value [95 % interval]."""

    def render(by_where: dict[str, Any]) -> str:
        parts = []
        for where, by_foot in by_where.items():
            cells = [
                f"{foot} " + ", ".join(_interval(s[m]) for m in measures)
                for foot, s in by_foot.items()
            ]
            parts.append(f"{where} maps: " + "; ".join(cells))
        return " | ".join(parts)

    return render


ROWS: tuple[Row, ...] = (
    Row(
        "Foot models (Fig. 3): (C_p, C_r) of ball, flat, soft [1/m]",
        ("01_foot_model.feet.ball", "01_foot_model.feet.flat", "01_foot_model.feet.soft"),
        lambda b, f, s: f"({b['cp']}, {b['cr']}), ({f['cp']}, {f['cr']}), ({s['cp']}, {s['cr']})",
        PAPER["feet"],
        "our presets on the trained range [-2.4, 2.4]^2",
    ),
    Row(
        "Fig. 4: each foot's own foothold is its cheapest (cost of the ball / flat / soft choice)",
        ("01_foot_model.fig4.cross_cost",),
        lambda c: "; ".join(
            f"{foot}: " + ", ".join(f"{v:.3f}" for v in row.values()) for foot, row in c.items()
        ),
        PAPER["fig4"],
        "rows: foot evaluated; columns: choice of ball, flat, soft (diagonal is the minimum)",
    ),
    Row(
        "Table I: classes, SEI (eq. 10), mean bin width",
        (
            "03_rebalancing.rebalancing.raw_classes",
            "03_rebalancing.rebalancing.raw_sei",
            "03_rebalancing.rebalancing.classes",
            "03_rebalancing.rebalancing.sei",
            "03_rebalancing.rebalancing.sei_feasible",
            "03_rebalancing.rebalancing.mean_bin_width",
        ),
        lambda rc, rs, c, s, sf, w: (
            f"{rc} / {rs:.2f} -> {c} / {s:.2f} ({sf:.2f} over feasible classes), width {w:.1f}"
        ),
        PAPER["table1"],
        "the infeasible class is left alone by Algorithm 1; its share caps eq. 10 over all classes",
    ),
    Row(
        "Network parameters",
        ("04_training.network.parameters",),
        lambda n: f"{n:,}",
        PAPER["parameters"],
        "same architecture",
    ),
    Row(
        "Training (Fig. 7): optimiser steps, epochs over the rows (patch x foot), best "
        "validation accuracy",
        (*EPOCH_KEYS, "04_training.training.best_val_accuracy"),
        lambda s, p, rows, a: f"{s:,} steps ({_row_epochs(s, p, rows):.2f} epochs), {a:.3f}",
        PAPER["training"],
        "CPU budget of the default profile (docs/deviations.md)",
    ),
    Row(
        "Test set: accuracy, RMSE (eq. 13), within one class, mIoU",
        (
            "05_rmse_heatmap.network.test.accuracy",
            "05_rmse_heatmap.network.test.rmse",
            "05_rmse_heatmap.network.test.within_one",
            "05_rmse_heatmap.network.test.miou",
        ),
        lambda a, r, w, m: f"{a:.3f}, {r:.3f}, {w:.3f}, {m:.3f}",
        PAPER["test"],
        "the released numbers recomputed from the authors' confusion matrix",
    ),
    Row(
        "Test set by the truth: feasible-cell accuracy and RMSE; infeasible recall, precision, "
        "share predicted in the 4 cheapest classes; the feasibility border's share of the squared "
        "error",
        (
            "05_rmse_heatmap.network.test",
            "05_rmse_heatmap.network.released_reweighted",
            "05_rmse_heatmap.network.test_infeasible_share",
        ),
        lambda t, r, share: (
            f"ours {_split(t)}; the released model reweighted to our {share:.0%} infeasible: "
            f"{_split(r)}"
        ),
        PAPER["test_feasibility"],
        "the error a robot pays for: an infeasible cell taken for a cheap one",
    ),
    Row(
        "Fig. 8: worst RMSE, trained and unseen feet",
        ("05_rmse_heatmap.network.worst_trained_rmse", "05_rmse_heatmap.network.worst_unseen_rmse"),
        lambda t, u: f"{t:.3f} trained, {u:.3f} unseen",
        PAPER["fig8"],
        "the worst foot of each split (README's generated finding compares the splits); "
        "learning_curve.md: one seed per budget",
    ),
    Row(
        "Inference latency, batch 1 (one 40 x 40 map)",
        ("05_rmse_heatmap.latency_ms.cnn_batch1",),
        lambda v: f"{v:.2f} ms",
        PAPER["latency_cnn"],
        "the committed run's CPU (environment.md), the default CNN planner: ONNX Runtime since "
        "issue 29 (its `latency_ms.cnn_backend`), frozen TorchScript before",
    ),
    Row(
        "Baseline latency",
        ("05_rmse_heatmap.latency_ms.baseline",),
        lambda v: f"{v:.2f} ms per whole map (vectorised)",
        PAPER["latency_baseline"],
        "ours evaluates every candidate of the map at once",
    ),
    Row(
        "The CNN against the oracle (issue 38): share of the oracle's J_e gain over the "
        "baseline that the CNN's choices realise at alpha_d 35, per foot; the same with the "
        "CNN's map stretched to the oracle's spread on each map (a diagnostic)",
        ("05_rmse_heatmap.contrast.feasible_expectation",),
        _contrast("realised_share", "realised_share_matched"),
        "not in the paper",
        "1 = all of the oracle's gain; test patches and the platform's maps as walked; 95 % "
        "bootstrap interval over maps",
    ),
    Row(
        "The CNN's cost-map contrast against the oracle's: median spread ratio within 5 cm "
        "and 10 cm of the nominal, median slope of the CNN's cost on the oracle's",
        ("05_rmse_heatmap.contrast.feasible_expectation",),
        _contrast("spread_ratio_5cm", "spread_ratio_10cm", "slope"),
        "not in the paper",
        "1 = the oracle's contrast (replicate.contrast); 95 % bootstrap intervals",
    ),
    Row(
        "The calibrated cost rule (isotonic map fit on validation): realised share per foot",
        ("05_rmse_heatmap.contrast.calibrated",),
        _contrast("realised_share"),
        "not in the paper",
        "cost_rule='calibrated' (replicate.calibration); the same maps",
    ),
    Row(
        "The contrast stretch (the CNN's cost scaled to the labels' spread within 10 cm on "
        "validation): realised share per foot",
        ("05_rmse_heatmap.contrast.contrast_stretch",),
        _contrast("realised_share"),
        "not in the paper",
        "calibration target 'contrast' (replicate.calibration.fit_contrast_stretch)",
    ),
    Row(
        "Ball feet on the platform, ours (CNN): max abs. pitch, roll [deg]",
        (_platform("ball", "cnn"),),
        _pitch_roll,
        PAPER["platform_ball_cnn"],
        "PyBullet, procedural platform, mean [95 % interval] over seeds",
    ),
    Row(
        "Ball feet on the platform, baseline: max abs. pitch, roll [deg]",
        (_platform("ball", "baseline"),),
        _pitch_roll,
        PAPER["platform_ball_baseline"],
        "",
    ),
    Row(
        "Soft feet on the platform, ours (CNN): max abs. pitch, roll [deg]",
        (_platform("soft", "cnn"),),
        _pitch_roll,
        PAPER["platform_soft_cnn"],
        "",
    ),
    Row(
        "Soft feet on the platform, baseline: max abs. pitch, roll [deg]",
        (_platform("soft", "baseline"),),
        _pitch_roll,
        PAPER["platform_soft_baseline"],
        "",
    ),
    Row(
        "Ball feet: ours (CNN) minus baseline, max abs. pitch, roll [deg]",
        (_difference("ball"),),
        _differences,
        _paper_difference("ball"),
        "difference of the means, 95 % Welch interval; negative: less tilt",
    ),
    Row(
        "Soft feet: ours (CNN) minus baseline, max abs. pitch, roll [deg]",
        (_difference("soft"),),
        _differences,
        _paper_difference("soft"),
        "",
    ),
    Row(
        "Flat feet (not in the paper): ours (CNN) minus baseline, max abs. pitch, roll [deg]",
        (_difference("flat"),),
        _differences,
        "not in the paper",
        "",
    ),
    Row(
        "The exact oracle minus baseline, max abs. pitch, roll [deg], per foot",
        ("06_platform_runs.platform.differences",),
        _oracle_differences,
        "not in the paper",
        "the oracle plans on the exact analytic cost the CNN approximates; it minimises all of "
        "eq. 9, so it bounds neither J_e nor the tilt",
    ),
    Row(
        "Flat feet on the platform, ours (CNN) and baseline: max abs. pitch, roll [deg]",
        (_platform("flat", "cnn"), _platform("flat", "baseline")),
        lambda o, b: f"ours: {_pitch_roll(o)}; baseline: {_pitch_roll(b)}",
        "not in the paper",
        "",
    ),
    *(
        Row(
            f"{foot.capitalize()} feet, per step on the platform, minus the baseline: J_e at "
            "touchdown [levels], slip [cm], tilt residual [deg], share moved > 3 cm",
            ("06_platform_runs.platform.steps",),
            lambda rows, f=foot: _steps(rows, f),
            "not measured",
            "mean over runs of each run's mean over its steps; 95 % Welch interval over runs",
        )
        for foot in ("ball", "soft", "flat")
    ),
    Row(
        "Platform density: nominal footholds a class above flat ground for some foot",
        ("06_platform_runs.platform.density",),
        lambda d: (
            f"{d['any']:.2f} (ball {d['ball']:.2f}, flat {d['flat']:.2f}, soft {d['soft']:.2f}); "
            f"feet differing by a class: {d['shape']:.2f}"
        ),
        "not reported",
        "exact oracle at a straight crawl's nominals over the measured section",
    ),
    Row(
        "alpha_d trade-off, ours (CNN): max(max abs. roll, pitch), speed, runs crossed",
        ("06_platform_runs.platform.alpha_d_sweep",),
        _tradeoff,
        "not plotted (Sec. IV-A names the trade-off)",
        "alpha_d in classes per metre; fewer seeds per point (platform_sweep_seeds)",
    ),
    Row(
        "alpha_d study (notebook 07): walks committed, smallest detectable difference",
        ("07_alpha_d_study.study",),
        _study,
        "not measured (Sec. IV-A names the trade-off)",
        "alpha_d 5-140 classes/m x 3 feet x CNN, oracle; baseline; 20 seeds per arm",
    ),
    *(
        Row(
            f"alpha_d study, {foot} feet: change per doubling of alpha_d (slope over log2 alpha_d)",
            ("07_alpha_d_study.study.trend_per_doubling",),
            _study_trend(foot),
            "Sec. IV-A: a larger alpha_d follows the reference, a smaller one picks high-grip "
            "footholds (not measured)",
            "least squares over every run of alpha_d 5-140, 95 % t interval; the claim: J_e up, "
            "moved share down",
        )
        for foot in ("ball", "flat", "soft")
    ),
    Row(
        "Speed, ours (CNN) vs baseline, ball feet [m/s]",
        (_platform("ball", "cnn"), _platform("ball", "baseline")),
        lambda o, b: f"{_ci(o, 'mean_speed_mps', 4)} vs {_ci(b, 'mean_speed_mps', 4)}",
        PAPER["speed"],
        "our reference speed sets a 0.05 m/s crawl",
    ),
    Row(
        "Stuck runs, ours (CNN) vs baseline, ball + soft feet",
        (
            _platform("ball", "cnn"),
            _platform("soft", "cnn"),
            _platform("ball", "baseline"),
            _platform("soft", "baseline"),
        ),
        lambda bo, so, bb, sb: (
            f"{bo['stuck'] + so['stuck']} of {bo['runs'] + so['runs']} vs "
            f"{bb['stuck'] + sb['stuck']} of {bb['runs'] + sb['runs']}"
        ),
        PAPER["stuck"],
        "stuck: under 2 cm of progress in 8 steps",
    ),
    *(Row(*row) for row in GRIP_ROWS),
)


def report_keys() -> list[str]:
    """Every ``results.json`` key the table reads."""
    return [key for row in ROWS for key in row.keys]


#: The provenance every notebook's section of ``results.json`` records (``metadata.<field>``)
#: that one run's sections share; ``metadata.commit`` may differ (a commit that changes no code).
SHARED_PROVENANCE = ("code_hash", "profile")


def sections(results: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The notebooks' sections of merged results: the entries named ``NN_...``."""
    return {
        name: value
        for name, value in results.items()
        if name[:2].isdigit() and name[2:3] == "_" and isinstance(value, dict)
    }


def provenance_problems(results: dict[str, Any]) -> list[str]:
    """Why ``results`` (a merged ``results.json``) is not the numbers of one run: a section
    without ``metadata.code_hash`` or ``metadata.profile``, or sections that differ in one
    (:data:`SHARED_PROVENANCE`; each value with the sections that hold it, a profile by the
    fields that differ). Empty when every section shares one code hash and one profile."""
    problems = []
    for field in SHARED_PROVENANCE:
        groups: dict[str, tuple[Any, list[str]]] = {}
        for name, section in sections(results).items():
            value = section.get("metadata", {}).get(field)
            if value is None:
                problems.append(f"{name}: no metadata.{field}")
                continue
            canonical = json.dumps(value, sort_keys=True)
            groups.setdefault(canonical, (value, []))[1].append(name)
        if len(groups) < 2:
            continue
        if field == "profile":
            fields = sorted({k for value, _ in groups.values() for k in value})
            differ = [
                k for k in fields if len({json.dumps(v.get(k)) for v, _ in groups.values()}) > 1
            ]
            labels = [", ".join(f"{k}={v.get(k)}" for k in differ) for v, _ in groups.values()]
        else:
            labels = [str(value)[:12] for value, _ in groups.values()]
        problems.append(
            f"metadata.{field} differs: "
            + "; ".join(
                f"{', '.join(names)}: {label}"
                for label, (_, names) in zip(labels, groups.values(), strict=True)
            )
        )
    return problems


def render_results(results: dict[str, Any]) -> str:
    """The markdown table of :data:`ROWS` from merged results; a row of a notebook the results
    have no section of is left out, one whose key is missing shows "not run"."""
    target = "make study" if results.get("profile") == "study" else "make reproduce"
    lines = [
        f"# Results: `{results.get('profile', '?')}` profile against the paper",
        "",
        "Generated by `python -m replicate.pipeline` from `results.json`; every value is",
        f"regenerated by `{target}`. Paper values from `replicate.paper`, each cited there",
        "to the paper's section, table or figure.",
        "",
        "| result | ours | paper | difference, in a word |",
        "| --- | --- | --- | --- |",
    ]
    for row in ROWS:
        if not any(key.split(".", 1)[0] in results for key in row.keys):
            continue  # a profile that does not run this row's notebook at all (the study)
        lines.append(f"| {row.what} | {ours(row, results)} | {row.paper} | {row.note} |")
    seconds = results.get("notebook_seconds", {})
    if seconds:
        times = ", ".join(f"{k} {v:.0f}" for k, v in sorted(seconds.items()))
        lines += ["", f"Notebook wall times [s]: {times}"]
    return "\n".join(lines) + "\n"


README = "README.md"
#: The README's generated block lies between these two lines (:func:`refresh_readme`).
README_BEGIN = "<!-- results:begin (generated from figures/default/results.json; do not edit) -->"
README_END = "<!-- results:end -->"
#: The only profile whose numbers the README quotes (its figures are the committed ones).
README_PROFILE = "default"

_FEET = ("ball", "flat", "soft")
_PLANNERS = {"cnn": "ours (CNN)", "oracle": "exact oracle", "baseline": "baseline"}


def _cells(render: Callable[[], list[str]], width: int) -> list[str]:
    """``render()``'s cells, or "not run" in every cell when a key it reads is absent."""
    try:
        return render()
    except KeyError:
        return ["not run"] * width


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "| " + " | ".join("---" for _ in header) + " |",
        *("| " + " | ".join(row) + " |" for row in rows),
    ]


def _crossed(row: dict[str, Any]) -> str:
    crossed = row["runs"] - row["stuck"] - row["falls"]
    notes = [f"{row[k]} {w}" for k, w in (("stuck", "stuck"), ("falls", "fell")) if row[k]]
    return f"{crossed} of {row['runs']}" + (f" ({', '.join(notes)})" if notes else "")


def render_readme_summary(results: dict[str, Any]) -> str:
    """The README's numbers (the block between :data:`README_BEGIN` and :data:`README_END`),
    rendered from merged results; the paper's from :mod:`replicate.paper`. A value whose notebook
    has not run shows "not run"."""
    r = results

    def get(key: str) -> Any:
        return lookup(r, key)

    reb, net = "03_rebalancing.rebalancing", "05_rmse_heatmap.network"
    distance = "06_platform_runs.platform.distance_m"
    cells = DATASET["feet"] * DATASET["maps_per_foot"] * DATASET["patch_cells"] ** 2
    t1 = TABLE_I
    lines = [
        f"Generated from [`results.json`](figures/{README_PROFILE}/results.json) of the committed "
        f"`{README_PROFILE}` run by `replicate.results` (every `make reproduce` refreshes it); the "
        "paper's numbers come from `replicate.paper`. Every row against the paper: "
        f"[results.md](figures/{README_PROFILE}/results.md).",
        "",
        "**Labels, rebalancing, training** (Table I, Table II)",
        "",
    ]
    rows = [
        [
            "SEI (eq. 10) over all classes, raw -> rebalanced",
            *_cells(lambda: [f"{get(reb + '.raw_sei'):.2f} -> {get(reb + '.sei'):.2f}"], 1),
            f"{t1['raw']['sei']:.2f} -> {t1['preprocessed']['sei']:.2f}",
        ],
        [
            "SEI over the feasible classes, raw -> rebalanced",
            *_cells(
                lambda: [
                    f"{get(reb + '.raw_sei_feasible'):.2f} -> {get(reb + '.sei_feasible'):.2f}"
                ],
                1,
            ),
            "not reported",
        ],
        [
            "classes, mean bin width [levels]",
            *_cells(lambda: [f"{get(reb + '.classes')}, {get(reb + '.mean_bin_width'):.1f}"], 1),
            f"{t1['preprocessed']['classes']}, {t1['preprocessed']['mean_bin_width']}",
        ],
        [
            "infeasible share of the label cells",
            *_cells(lambda: [f"{get('02_dataset_synthesis.dataset.infeasible_fraction'):.0%}"], 1),
            f"{FIG6_MAX_COST_SAMPLES / cells:.0%} (Fig. 6's caption)",
        ],
        [
            "network parameters",
            *_cells(lambda: [f"{get('04_training.network.parameters'):,}"], 1),
            PAPER["parameters"],
        ],
        [
            "training: epochs over the training rows (a patch with one foot)",
            *_cells(
                lambda: [
                    f"{_row_epochs(*(get(k) for k in EPOCH_KEYS)):.2f} over "
                    f"{get('02_dataset_synthesis.dataset.rows.train'):,} "
                    f"(on {get('04_training.training.device')})"
                ],
                1,
            ),
            f"{TRAINING['epochs_run']} (dataset: {DATASET['feet']} feet x "
            f"{DATASET['maps_per_foot']:,} maps)",
        ],
    ]
    lines += _table(["", "ours", "paper"], rows)

    def metrics(key: str) -> list[str]:
        m = get(key)
        return [
            f"{m['accuracy']:.3f}",
            f"{m['rmse']:.2f}",
            f"{m['within_one']:.3f}",
            f"{m['miou']:.3f}",
        ]

    lines += ["", "**Test metrics** (eq. 13; RMSE in classes)", ""]
    lines += _table(
        ["test split", "accuracy", "RMSE", "within one class", "mean IoU"],
        [
            ["ours, trained feet", *_cells(lambda: metrics(net + ".test"), 4)],
            ["ours, the 12 unseen feet", *_cells(lambda: metrics(net + ".unseen"), 4)],
            [
                "authors' released model (their data)",
                *_cells(lambda: metrics(net + ".released"), 4),
            ],
        ],
    )

    # Regret is in classes (eq. 9 on the class index); results written before it, in levels.
    try:
        unit = "classes" if "median regret [classes]" in get(f"{net}.regret.ball") else "levels"
    except (KeyError, TypeError):
        unit = "classes"

    def regret(foot: str) -> list[str]:
        row = get(f"{net}.regret.{foot}")
        return [
            f"{row[f'median regret [{unit}]']:.2f}",
            f"{row[f'mean regret [{unit}]']:.2f}",
            f"{row['median distance [m]'] * 100:.0f} cm",
        ]

    scale = "the fractional class index" if unit == "classes" else "the 0-255 label scale"
    lines += [
        "",
        "**Foothold regret** (analytic cost at the network's choice minus the optimum, "
        f"on {scale})",
        "",
    ]
    lines += _table(
        ["feet", f"median [{unit}]", f"mean [{unit}]", "median distance to the optimum"],
        [[foot, *_cells(lambda f=foot: regret(f), 3)] for foot in _FEET],
    )

    lines += [
        "",
        "**Planners offline** (Fig. 9, Sec. VII-C): mean analytic `J_e` at each "
        "planner's choice (lower fits the foot better), median latency per 40 x 40 map",
        "",
    ]
    offline_rows = [
        [
            foot,
            *_cells(
                lambda f=foot: [
                    f"{get(f'05_rmse_heatmap.offline.{p}.{f}.J_e_mean'):.3f}" for p in _PLANNERS
                ],
                3,
            ),
        ]
        for foot in _FEET
    ]
    paper_latency = {
        "cnn": f"{LATENCY_MS['cnn_per_map']} ms onboard",
        "oracle": "not in the paper",
        "baseline": "{}-{} ms per candidate".format(*LATENCY_MS["baseline_per_candidate"]),
    }
    latency_key = {"cnn": "cnn_batch1", "oracle": "oracle", "baseline": "baseline"}
    offline_rows.append(
        [
            "latency [ms]",
            *_cells(
                lambda: [
                    f"{get(f'05_rmse_heatmap.latency_ms.{latency_key[p]}'):.1f}" for p in _PLANNERS
                ],
                3,
            ),
        ]
    )
    offline_rows.append(["paper latency", *(paper_latency[p] for p in _PLANNERS)])
    lines += _table(["", *_PLANNERS.values()], offline_rows)

    lines += [
        "",
        "**Platform runs** (Sec. VI, in PyBullet): runs, one per seed, that crossed the whole "
        f"distance ({_cells(lambda: [f'{get(distance)} m'], 1)[0]})",
        "",
    ]
    lines += _table(
        ["feet", *_PLANNERS.values()],
        [
            [foot, *_cells(lambda f=foot: [_crossed(get(_platform(f, p))) for p in _PLANNERS], 3)]
            for foot in _FEET
        ],
    )

    def first_metre(foot: str, planner: str) -> str:
        row = get(_platform(foot, planner))
        return f"{row['max_abs_roll_deg_1m']:.1f}, {row['max_abs_pitch_deg_1m']:.1f}"

    lines += [
        "",
        "Max |roll|, |pitch| [deg] over the first metre, where every run "
        "compares like for like (mean over seeds; intervals in results.md):",
        "",
    ]
    lines += _table(
        ["feet", "ours (CNN)", "baseline", "paper: ours", "paper: baseline"],
        [
            [
                foot,
                *_cells(lambda f=foot: [first_metre(f, "cnn"), first_metre(f, "baseline")], 2),
                f"{PLATFORM[foot]['ours']['roll']:.2f}, {PLATFORM[foot]['ours']['pitch']:.2f}",
                f"{PLATFORM[foot]['baseline']['roll']:.2f}, "
                f"{PLATFORM[foot]['baseline']['pitch']:.2f}",
            ]
            for foot in ("ball", "soft")
        ],
    )

    def difference(foot: str) -> list[str]:
        row = get(_difference(foot))
        return [_diff(row, "max_abs_pitch_deg"), _diff(row, "max_abs_roll_deg")]

    lines += [
        "",
        "Ours (CNN) minus the baseline, mean max |pitch| and |roll| over the whole run [deg], "
        "95 % Welch interval (negative: ours tilts the base less):",
        "",
    ]
    lines += _table(
        ["feet", "pitch", "roll", "paper (one run each)"],
        [
            [
                foot,
                *_cells(lambda f=foot: difference(f), 2),
                _paper_difference(foot).removesuffix(" (one run each, real robot)")
                if foot in PLATFORM
                else "not in the paper",
            ]
            for foot in _FEET
        ],
    )

    lines += [
        "",
        "Per step, what a foot-aware planner is for (notebook 06's mechanism): ours (CNN) and the "
        "oracle minus the baseline, mean over runs of each run's mean over its steps on the "
        "platform, 95 % Welch interval (negative: lower cost, less slip, a base closer to what "
        "the feet predict, fewer moves):",
        "",
    ]
    try:
        report = step_report(get("06_platform_runs.platform.steps"))
    except KeyError:
        report = STEP_REPORT
    lines += _table(
        ["feet", "planner", *(label for _, label, _ in report)],
        [
            [
                foot,
                label,
                *_cells(
                    lambda f=foot, p=planner: [
                        _step(get("06_platform_runs.platform.steps"), f, p, m) for m, _, _ in report
                    ],
                    len(report),
                ),
            ]
            for foot in _FEET
            for planner, label in (("cnn", "ours (CNN)"), ("oracle", "exact oracle"))
        ],
    )

    def offsets(foot: str, planner: str) -> str:
        row = get(f"06_platform_runs.platform.foothold_offsets.foot={foot}&planner={planner}")
        return (
            f"{row['median_distance_m'] * 100:.1f} cm, {row['moved_share']:.0%}, "
            f"{row['height_change_m'] * 100:+.2f} cm"
        )

    lines += [
        "",
        "Where the planners put the feet on the platform (all seeds): median distance from the "
        "nominal, share moved more than 3 cm, mean height change of the terrain (negative: down):",
        "",
    ]
    lines += _table(
        ["feet", *_PLANNERS.values()],
        [[foot, *_cells(lambda f=foot: [offsets(f, p) for p in _PLANNERS], 3)] for foot in _FEET],
    )
    return "\n".join(lines) + "\n"


def readme_block(text: str, markers: tuple[str, str] = (README_BEGIN, README_END)) -> str:
    """The text between the README's markers (the default profile's block, or ``markers``);
    ``ValueError`` if they are missing."""
    begin, end_marker = markers
    try:
        start = text.index(begin) + len(begin)
        end = text.index(end_marker, start)
    except ValueError:
        raise ValueError(f"README lacks the lines {begin!r} ... {end_marker!r}") from None
    return text[start:end].strip("\n") + "\n"


def refresh_readme(results: dict[str, Any], readme: Path, profile: str = README_PROFILE) -> bool:
    """Rewrite the README's generated blocks of ``profile`` (:func:`readme_blocks`: its table
    and its claims) from ``results``; only the blocks change. Returns whether the file changed
    (False, too, when it has no markers or the profile no block: nothing to refresh)."""
    if not readme.is_file():
        return False
    text = readme.read_text()
    changed = False
    for begin, end_marker, render in readme_blocks(profile):
        try:
            old = readme_block(text, (begin, end_marker))
        except ValueError:
            continue
        new = render(results)
        if new == old:
            continue
        start = text.index(begin) + len(begin)
        end = text.index(end_marker, start)
        text = text[:start] + "\n" + new + text[end:]
        changed = True
    if changed:
        atomic_write_bytes(readme, text.encode())
    return changed


def stale_readme_blocks(readme: str, results: dict[str, dict[str, Any]]) -> list[str]:
    """The generated blocks of README text ``readme`` that are not the render of ``results``
    (profile -> its results.json) or whose markers are missing: ``[]`` when all are current."""
    stale = []
    for profile, data in results.items():
        for begin, end_marker, render in readme_blocks(profile):
            try:
                current = readme_block(readme, (begin, end_marker)) == render(data)
            except ValueError:
                current = False
            if not current:
                stale.append(begin)
    return stale


def _claim(render: Callable[[dict[str, Any]], str]) -> Callable[[dict[str, Any]], str]:
    """A claim block's render that says which key it lacks instead of failing."""
    return functools.partial(render_safely, render)


def readme_blocks(profile: str) -> list[tuple[str, str, Callable[[dict[str, Any]], str]]]:
    """Every generated README block of ``profile``: its table (:data:`README_BLOCKS`) and its
    findings (:data:`replicate.claims.CLAIMS`), as (begin marker, end marker, render)."""
    blocks = [README_BLOCKS[profile]] if profile in README_BLOCKS else []
    source = f"figures/{profile}/results.json"
    for name, render in CLAIMS.get(profile, {}).items():
        blocks.append((*claims_markers(name, source), _claim(render)))
    return blocks


#: The study's README block: notebook 07's trends, from the committed ``study`` results.
README_STUDY_BEGIN = "<!-- study:begin (generated from figures/study/results.json; do not edit) -->"
README_STUDY_END = "<!-- study:end -->"
README_STUDY_PROFILE = "study"


def render_readme_study(results: dict[str, Any]) -> str:
    """The README's study block: walks committed, and per foot and planner the change per
    doubling of alpha_d of each :data:`STUDY_TRENDS` measure with its 95 % interval, the smallest
    detectable difference in mean max |roll| beside it."""
    key = "07_alpha_d_study.study"
    lines = [
        f"Generated from [`results.json`](figures/{README_STUDY_PROFILE}/results.json) of the "
        f"committed study by `replicate.results` (`make study` refreshes it): "
        + _cells(
            lambda: [
                f"{lookup(results, key + '.walks')} of "
                f"{lookup(results, key + '.walks_planned')} walks committed"
            ],
            1,
        )[0]
        + _stale_note(results, key)
        + ". Change per doubling of alpha_d (least-squares slope over log2 alpha_d of every "
        "distinct walk of alpha_d 5-140), 95 % interval; an interval that holds zero is no trend; "
        f"detectable difference at alpha_d {PRIMARY_ALPHA_D:g}, over the runs that crossed.",
        "",
    ]

    def cells(foot: str, planner: str) -> list[str]:
        trend = lookup(results, key + ".trend_per_doubling")
        out = []
        for measure, _, spec in STUDY_TRENDS:
            r = _trend_row(trend, foot, planner, measure)
            out.append(_slope(r, spec) if r["runs"] else "n/a")
        detectable = [
            d["detectable_difference"]
            for d in _primary_detectable(lookup(results, key + ".detectable_max_abs_roll_deg"))
            if d["foot"] == foot
        ]
        known = [d for d in detectable if d is not None and d == d]  # None / NaN: too few runs
        out.append(f"{known[0]:.2f} deg" if known else "n/a")
        return out

    header = [
        "feet",
        "planner",
        *(label for _, label, _ in STUDY_TRENDS),
        "detectable difference, max abs. roll",
    ]
    try:
        planners = _study_planners(lookup(results, key + ".trend_per_doubling"))
    except KeyError:
        planners = []
    rows = [
        [foot, _PLANNERS[planner], *_cells(lambda f=foot, p=planner: cells(f, p), 5)]
        for foot in _FEET
        for planner in planners or ("cnn", "oracle")
    ]
    return "\n".join([*lines, *_table(header, rows)]) + "\n"


def _stale_note(results: dict[str, Any], key: str) -> str:
    """What the study block says of walks of an earlier simulation."""
    try:
        stale = bool(lookup(results, key + ".drawn_stale"))
    except KeyError:
        return ""
    return (
        " (**stale**: walked by an earlier version of the simulation, not this code's; "
        "`make study` reruns them)"
        if stale
        else ""
    )


#: profile -> (begin marker, end marker, render) of each generated README block.
README_BLOCKS: dict[str, tuple[str, str, Callable[[dict[str, Any]], str]]] = {
    README_PROFILE: (README_BEGIN, README_END, render_readme_summary),
    README_STUDY_PROFILE: (README_STUDY_BEGIN, README_STUDY_END, render_readme_study),
    GRIP_PROFILE: (README_GRIP_BEGIN, README_GRIP_END, render_readme_grip),
}


def write_results_md(profile_name: str, root: Path | None = None) -> Path:
    """Render ``figures/<profile>/results.md`` from its ``results.json``; for the ``default`` and
    ``study`` profiles also refresh the README's generated block (:func:`refresh_readme`)."""
    folder = figures_dir(profile_name, root)
    results = read_json(folder / "results.json")
    path = atomic_write_bytes(folder / RESULTS_MD, render_results(results).encode())
    refresh_readme(results, (root or project_root()) / README, profile_name)
    return path
