"""``results.md``: one row per headline result of the paper, ours beside the paper's.

Every row names the ``results.json`` keys it reads (dotted paths), so a test can check that the
merged JSON holds all of them; a row whose notebook has not run shows "not run". The platform
rows summarise notebook 06's per-condition means with their 95 % intervals (Student t over seeds).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from replicate.paper import RESULTS as PAPER
from replicate.results.format import (
    EPOCH_KEYS,
    PLANNERS,
    STUDY_TRENDS,
    at_alpha_d,
    difference_key,
    differences_text,
    interval_text,
    oracle_differences,
    paper_difference,
    pitch_roll_text,
    platform_key,
    primary_detectable,
    row_epochs,
    slope_text,
    split_metrics,
    steps_text,
    study_planners,
    tradeoff_text,
    trend_row,
    with_ci,
)
from replicate.results.grip import GRIP_ROWS
from replicate.results.provenance import lookup

__all__ = [
    "RESULTS_MD",
    "ROWS",
    "Row",
    "ours",
    "render_results",
    "report_keys",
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


def _study(study: dict[str, Any]) -> str:
    """Notebook 07's study: walks committed of those planned, and per foot the smallest
    difference in mean max |roll| it detects at 80 % power."""
    out = f"{study['walks']} of {study['walks_planned']} walks"
    if study.get("drawn_stale"):
        out += " (stale: walked by an earlier simulation; `make study` reruns them)"
    detectable = [
        r
        for r in primary_detectable(study["detectable_max_abs_roll_deg"])
        if r["detectable_difference"] is not None
    ]
    if not detectable:
        return out + "; too few runs per arm for a detectable difference"
    return (
        out
        + "; detectable difference in mean max abs. roll at 80 % power"
        + f"{at_alpha_d(detectable)}: "
        + ", ".join(
            f"{r['foot']} {r['detectable_difference']:.2f} deg ({r['runs_per_arm']} runs per arm)"
            for r in detectable
        )
    )


def _study_trend(foot: str) -> Callable[[list[dict[str, Any]]], str]:
    """Notebook 07's slopes per doubling of alpha_d of one foot, CNN then oracle."""

    def render(trend: list[dict[str, Any]]) -> str:
        parts = []
        for planner in study_planners(trend):
            cells, runs = [], 0
            for measure, label, spec in STUDY_TRENDS:
                r = trend_row(trend, foot, planner, measure)
                runs = max(runs, r["runs"])
                cells.append(f"{label} {slope_text(r, spec) if r['runs'] else 'n/a'}")
            parts.append(f"{PLANNERS[planner]} ({runs} runs): " + ", ".join(cells))
        if not parts:
            raise KeyError(f"{foot}: no trend")
        return "; ".join(parts)

    return render


def _contrast(*measures: str) -> Callable[[dict[str, Any]], str]:
    """Notebook 05's CNN-against-oracle numbers of one cost rule (issue 38): per set of maps
    and foot, each measure's value [95 % interval]."""

    def render(by_where: dict[str, Any]) -> str:
        parts = []
        for where, by_foot in by_where.items():
            cells = [
                f"{foot} " + ", ".join(interval_text(s[m]) for m in measures)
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
        lambda s, p, rows, a: f"{s:,} steps ({row_epochs(s, p, rows):.2f} epochs), {a:.3f}",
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
            f"ours {split_metrics(t)}; the released model reweighted to our {share:.0%} "
            f"infeasible: {split_metrics(r)}"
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
        (platform_key("ball", "cnn"),),
        pitch_roll_text,
        PAPER["platform_ball_cnn"],
        "PyBullet, procedural platform, mean [95 % interval] over seeds",
    ),
    Row(
        "Ball feet on the platform, baseline: max abs. pitch, roll [deg]",
        (platform_key("ball", "baseline"),),
        pitch_roll_text,
        PAPER["platform_ball_baseline"],
        "",
    ),
    Row(
        "Soft feet on the platform, ours (CNN): max abs. pitch, roll [deg]",
        (platform_key("soft", "cnn"),),
        pitch_roll_text,
        PAPER["platform_soft_cnn"],
        "",
    ),
    Row(
        "Soft feet on the platform, baseline: max abs. pitch, roll [deg]",
        (platform_key("soft", "baseline"),),
        pitch_roll_text,
        PAPER["platform_soft_baseline"],
        "",
    ),
    Row(
        "Ball feet: ours (CNN) minus baseline, max abs. pitch, roll [deg]",
        (difference_key("ball"),),
        differences_text,
        paper_difference("ball"),
        "difference of the means, 95 % Welch interval; negative: less tilt",
    ),
    Row(
        "Soft feet: ours (CNN) minus baseline, max abs. pitch, roll [deg]",
        (difference_key("soft"),),
        differences_text,
        paper_difference("soft"),
        "",
    ),
    Row(
        "Flat feet (not in the paper): ours (CNN) minus baseline, max abs. pitch, roll [deg]",
        (difference_key("flat"),),
        differences_text,
        "not in the paper",
        "",
    ),
    Row(
        "The exact oracle minus baseline, max abs. pitch, roll [deg], per foot",
        ("06_platform_runs.platform.differences",),
        oracle_differences,
        "not in the paper",
        "the oracle plans on the exact analytic cost the CNN approximates; it minimises all of "
        "eq. 9, so it bounds neither J_e nor the tilt",
    ),
    Row(
        "Flat feet on the platform, ours (CNN) and baseline: max abs. pitch, roll [deg]",
        (platform_key("flat", "cnn"), platform_key("flat", "baseline")),
        lambda o, b: f"ours: {pitch_roll_text(o)}; baseline: {pitch_roll_text(b)}",
        "not in the paper",
        "",
    ),
    *(
        Row(
            f"{foot.capitalize()} feet, per step on the platform, minus the baseline: J_e at "
            "touchdown [levels], slip [cm], tilt residual [deg], share moved > 3 cm",
            ("06_platform_runs.platform.steps",),
            lambda rows, f=foot: steps_text(rows, f),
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
        tradeoff_text,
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
        (platform_key("ball", "cnn"), platform_key("ball", "baseline")),
        lambda o, b: f"{with_ci(o, 'mean_speed_mps', 4)} vs {with_ci(b, 'mean_speed_mps', 4)}",
        PAPER["speed"],
        "our reference speed sets a 0.05 m/s crawl",
    ),
    Row(
        "Stuck runs, ours (CNN) vs baseline, ball + soft feet",
        (
            platform_key("ball", "cnn"),
            platform_key("soft", "cnn"),
            platform_key("ball", "baseline"),
            platform_key("soft", "baseline"),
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
