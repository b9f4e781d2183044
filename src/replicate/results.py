"""``results.md``: one row per headline result of the paper, ours beside the paper's.

Every row names the ``results.json`` keys it reads (dotted paths), so a test can check that the
merged JSON holds all of them; a row whose notebook has not run shows "not run". The platform
rows summarise notebook 06's per-condition means with their 95 % intervals (Student t over seeds).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from replicate.paths import figures_dir
from replicate.storage import atomic_write_bytes, read_json

RESULTS_MD = "results.md"


@dataclass(frozen=True)
class Row:
    """A results-table row: ``render`` turns the values at ``keys`` into our value's text."""

    what: str
    keys: tuple[str, ...]
    render: Callable[..., str]
    paper: str
    note: str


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


def _ci(row: dict[str, Any], key: str, digits: int = 2) -> str:
    low, high = row[f"{key}_ci95"]
    if low is None or high is None or low != low:  # None / NaN: a single run
        return f"{row[key]:.{digits}f}"
    return f"{row[key]:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def _platform(foot: str, planner: str) -> str:
    return f"06_platform_runs.platform.summary.foot={foot}&planner={planner}"


def _pitch_roll(row: dict[str, Any]) -> str:
    return (
        f"whole run: pitch {_ci(row, 'max_abs_pitch_deg')}, roll {_ci(row, 'max_abs_roll_deg')}; "
        f"first 1 m: pitch {_ci(row, 'max_abs_pitch_deg_1m')}, "
        f"roll {_ci(row, 'max_abs_roll_deg_1m')} "
        f"({row['runs']} runs, {row['stuck']} stuck, {row['falls']} fell, "
        f"{row['travelled_m']:.2f} m travelled on average)"
    )


ROWS: tuple[Row, ...] = (
    Row(
        "Foot models (Fig. 3): (C_p, C_r) of ball, flat, soft [1/m]",
        ("01_foot_model.feet.ball", "01_foot_model.feet.flat", "01_foot_model.feet.soft"),
        lambda b, f, s: f"({b['cp']}, {b['cr']}), ({f['cp']}, {f['cr']}), ({s['cp']}, {s['cr']})",
        "3 feet as points of the (C_p, C_r) plane",
        "our presets on the trained range [-2.4, 2.4]^2",
    ),
    Row(
        "Fig. 4: each foot's own foothold is its cheapest (cost of the ball / flat / soft choice)",
        ("01_foot_model.fig4.cross_cost",),
        lambda c: "; ".join(
            f"{foot}: " + ", ".join(f"{v:.3f}" for v in row.values()) for foot, row in c.items()
        ),
        "ball -> hollow, flat -> flat, soft -> bump",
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
        "256 / 0.69 -> 17 / 0.90, width 14.5",
        "70 % of our label cells are infeasible, which caps eq. 10 over all classes",
    ),
    Row(
        "Network parameters",
        ("04_training.network.parameters",),
        lambda n: f"{n:,}",
        "2,067,934",
        "same architecture",
    ),
    Row(
        "Training (Fig. 7): epochs, best validation accuracy",
        ("04_training.training.epochs_run", "04_training.training.best_val_accuracy"),
        lambda e, a: f"{e} epochs, {a:.3f}",
        "up to 400 epochs, early stopping",
        "CPU budget of the default profile (environment.md)",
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
        "released model on its test set: 0.892, 0.591, 0.988, 0.746",
        "the released numbers recomputed from the authors' confusion matrix",
    ),
    Row(
        "Fig. 8: worst RMSE, trained and unseen feet",
        ("05_rmse_heatmap.network.worst_trained_rmse", "05_rmse_heatmap.network.worst_unseen_rmse"),
        lambda t, u: f"{t:.3f} trained, {u:.3f} unseen",
        "RMSE < 1 class over the design space",
        "unseen feet are as good as trained ones; the level is set by the training budget",
    ),
    Row(
        "Inference latency, batch 1 (one 40 x 40 map)",
        ("05_rmse_heatmap.latency_ms.cnn_batch1",),
        lambda v: f"{v:.2f} ms",
        "8.5 ms for 1,600 candidates (onboard)",
        "this 2-core CPU, frozen TorchScript",
    ),
    Row(
        "Baseline latency",
        ("05_rmse_heatmap.latency_ms.baseline",),
        lambda v: f"{v:.2f} ms per whole map (vectorised)",
        "0.5-2.5 ms per candidate",
        "ours evaluates every candidate of the map at once",
    ),
    Row(
        "Ball feet on the platform, ours (CNN): max abs. pitch, roll [deg]",
        (_platform("ball", "cnn"),),
        _pitch_roll,
        "3.98, 4.67",
        "PyBullet, procedural platform, mean [95 % interval] over seeds",
    ),
    Row(
        "Ball feet on the platform, baseline: max abs. pitch, roll [deg]",
        (_platform("ball", "baseline"),),
        _pitch_roll,
        "6.16, 6.36",
        "",
    ),
    Row(
        "Soft feet on the platform, ours (CNN): max abs. pitch, roll [deg]",
        (_platform("soft", "cnn"),),
        _pitch_roll,
        "4.28, 3.97",
        "",
    ),
    Row(
        "Soft feet on the platform, baseline: max abs. pitch, roll [deg]",
        (_platform("soft", "baseline"),),
        _pitch_roll,
        "5.40, 7.34 (got stuck)",
        "",
    ),
    Row(
        "Speed, ours (CNN) vs baseline, ball feet [m/s]",
        (_platform("ball", "cnn"), _platform("ball", "baseline")),
        lambda o, b: f"{_ci(o, 'mean_speed_mps', 4)} vs {_ci(b, 'mean_speed_mps', 4)}",
        "0.0197 vs 0.0288 (0.4 m/s reference)",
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
        "0 vs 1 (soft feet)",
        "stuck: under 2 cm of progress in 8 steps",
    ),
)


def report_keys() -> list[str]:
    """Every ``results.json`` key the table reads."""
    return [key for row in ROWS for key in row.keys]


def render_results(results: dict[str, Any]) -> str:
    """The markdown table of :data:`ROWS` from merged results."""
    lines = [
        f"# Results: `{results.get('profile', '?')}` profile against the paper",
        "",
        "Generated by `python -m replicate.pipeline` from `results.json`; every value is",
        "regenerated by `make reproduce`. Paper values from design.md / paper.md.",
        "",
        "| result | ours | paper | difference, in a word |",
        "| --- | --- | --- | --- |",
    ]
    for row in ROWS:
        try:
            ours = row.render(*(lookup(results, key) for key in row.keys))
        except KeyError:
            ours = "not run"
        lines.append(f"| {row.what} | {ours} | {row.paper} | {row.note} |")
    seconds = results.get("notebook_seconds", {})
    if seconds:
        times = ", ".join(f"{k} {v:.0f}" for k, v in sorted(seconds.items()))
        lines += ["", f"Notebook wall times [s]: {times}"]
    return "\n".join(lines) + "\n"


def write_results_md(profile_name: str, root: Path | None = None) -> Path:
    """Render ``figures/<profile>/results.md`` from its ``results.json``."""
    folder = figures_dir(profile_name, root)
    results = read_json(folder / "results.json")
    return atomic_write_bytes(folder / RESULTS_MD, render_results(results).encode())
