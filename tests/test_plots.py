"""Every public plotting function draws a Figure from tiny synthetic inputs, and every figure
draws each planner in the same colour."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_rgba, to_rgba_array
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from replicate.calibration import reliability_curve
from replicate.foot import PRESETS, training_feet, unseen_feet
from replicate.labels import INFEASIBLE
from replicate.maps import cell_position
from replicate.plots import PLANNER_COLOURS, PLANNER_LABELS, save_figure, top_down
from replicate.plots import dataset as dataset_plots
from replicate.plots import foot as foot_plots
from replicate.plots import network as network_plots
from replicate.plots import platform as platform_plots
from replicate.sim.world import Heightfield

N = 16  # cells per side of the synthetic maps
RES = 0.02
PLANNERS = ("cnn", "oracle", "baseline")


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _rng() -> np.random.Generator:
    return np.random.default_rng(0)


def _patch() -> np.ndarray:
    return _rng().normal(0.0, 0.02, (N, N)) - 0.5


def _field() -> Heightfield:
    return Heightfield(_rng().normal(0.0, 0.01, (40, 16)), 0.05, (-0.5, -0.4))


def _log() -> pd.DataFrame:
    t = np.linspace(0.0, 3.0, 30)
    return pd.DataFrame(
        {
            "phase": ["settle"] * 3 + ["walk"] * 27,
            "t": t,
            "travelled": np.linspace(0.0, 1.0, 30),
            "x": np.linspace(0.0, 1.0, 30),
            "y": 0.01 * np.sin(t),
            "yaw": 0.02 * t,
            "roll": 0.03 * np.sin(3 * t),
            "pitch": 0.02 * np.cos(2 * t),
        }
    )


def _footholds() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "t": np.linspace(0.5, 3.0, 8),
            "leg": ["LF", "RF", "LH", "RH"] * 2,
            "planned_x": np.linspace(0.0, 1.0, 8),
            "planned_y": np.tile([0.2, -0.2], 4),
            "touchdown_x": np.linspace(0.0, 1.0, 8),
            "touchdown_y": np.tile([0.2, -0.2], 4),
        }
    )


def _summary() -> pd.DataFrame:
    rows = [
        {
            "foot": foot,
            "planner": planner,
            "max_abs_roll_deg": 4.0,
            "max_abs_roll_deg_ci95": (3.0, 5.0),
            "max_abs_pitch_deg": 3.0,
            "max_abs_pitch_deg_ci95": (2.5, 3.5),
            "mean_speed_mps": 0.03,
            "max_slip_m": 0.01,
            "travelled_m": 1.0,
            "stuck": 0,
            "falls": 0,
            "runs": 2,
        }
        for foot in ("ball", "soft")
        for planner in PLANNERS
    ]
    return pd.DataFrame(rows)


def _choices() -> dict[tuple[str, str], list[tuple[int, int]]]:
    rng = _rng()
    return {
        (p, f): [tuple(int(v) for v in rng.integers(0, N, 2)) for _ in range(2)]
        for p in PLANNERS
        for f in ("ball", "soft")
    }


def _kinematic_maps() -> dict:
    rng = _rng()
    reasons = {
        "outside_workspace": rng.random((N, N)) < 0.2,
        "leg_collision": rng.random((N, N)) < 0.1,
        "self_collision": np.zeros((N, N), dtype=bool),
    }
    cost = np.where(reasons["outside_workspace"] | reasons["leg_collision"], np.inf, 0.5)
    return {"flat": (_patch(), cost, reasons), "no reasons": (_patch(), cost, {})}


def _slices() -> tuple[dict, dict, dict]:
    u, v = np.meshgrid(np.linspace(-0.3, 0.3, 12), np.linspace(-0.3, 0.3, 12), indexing="ij")
    slices = {"xz": (u, v, 0.1 - np.hypot(u, v)), "xy": (u, v, 0.15 - np.hypot(u, v))}
    return slices, {"xz": ("x", "z"), "xy": ("x", "y")}, {"xz": (0.0, -0.1)}


def _labels() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    rng = _rng()
    inputs = rng.normal(0.0, 0.02, (2, N, N)).astype(np.float16)
    labels = {f: rng.integers(0, 256, (2, N, N)).astype(np.uint8) for f in ("ball", "soft")}
    return inputs, labels


def _counts() -> np.ndarray:
    return _rng().integers(1, 1000, 256)


CASES = {
    "plot_soles": lambda: foot_plots.plot_soles(PRESETS, RES),
    "plot_design_space": lambda: foot_plots.plot_design_space(
        training_feet(), unseen_feet(), PRESETS
    ),
    "plot_cost_maps": lambda: foot_plots.plot_cost_maps(
        _patch(),
        PRESETS,
        {f: np.where(_rng().random((N, N)) < 0.1, np.inf, 1.0) for f in PRESETS},
        {"ball": (3, 4), "flat": (8, 8), "soft": (10, 6)},
        (8, 8),
        RES,
    ),
    "plot_workspace_slices": lambda: foot_plots.plot_workspace_slices(*_slices()),
    "plot_kinematic_maps": lambda: foot_plots.plot_kinematic_maps(_kinematic_maps(), RES),
    "plot_world_map": lambda: dataset_plots.plot_world_map(
        _rng().random((30, 30)) * 0.1, np.arange(9).reshape(3, 3), 0.1
    ),
    "plot_sample_labels": lambda: dataset_plots.plot_sample_labels(*_labels(), RES),
    "plot_foot_level_distributions": lambda: dataset_plots.plot_foot_level_distributions(
        {"ball": _counts(), "soft": _counts()[::-1].copy()}
    ),
    "plot_fig6": lambda: dataset_plots.plot_fig6(
        _counts(), [0, 10, 50, 255], [9, 49, 254, 255], np.array([100, 200, 300, 50])
    ),
    "plot_training_curves": lambda: network_plots.plot_training_curves(
        pd.DataFrame(
            {
                "epoch": [1, 2, 3],
                "val_accuracy": [0.2, 0.4, 0.5],
                "train_loss": [3.0, 2.0, 1.5],
                "val_loss": [3.2, 2.4, 2.0],
                "val_rmse": [2.5, 1.9, 2.0],
            }
        )
    ),
    "plot_rmse_heatmap": lambda: network_plots.plot_rmse_heatmap(
        [(cp, cr, cp == cr, 0.5) for cp in (-2.4, 0.0, 2.4) for cr in (-2.4, 0.0, 2.4)],
        (np.linspace(-2.4, 2.4, 4), np.linspace(-2.4, 2.4, 4), _rng().random((4, 4))),
    ),
    "plot_regret": lambda: network_plots.plot_regret(
        {"ball": np.array([0.0, 1.0, np.inf, 3.0])}, {"ball": np.array([0.0, 0.02, np.nan])}
    ),
    "plot_planner_choices": lambda: network_plots.plot_planner_choices(
        _labels()[0].astype(np.float64), _choices(), (8, 8), RES
    ),
    "plot_reliability": lambda: network_plots.plot_reliability(
        {"network": reliability_curve(_rng().uniform(0, 15, 500), _rng().uniform(0, 15, 500))}
    ),
    "plot_contrast": lambda: network_plots.plot_contrast(
        {
            where: {
                foot: {
                    "spread_ratio_5cm": [0.5, 0.4, 0.6],
                    "spread_ratio_10cm": [0.7, 0.6, 0.8],
                    "slope": [0.9, 0.8, 1.0],
                    "realised_share": [0.6, float("nan"), float("nan")],
                }
                for foot in ("ball", "soft")
            }
            for where in ("test", "platform")
        }
    ),
    "plot_platform": lambda: platform_plots.plot_platform(_field()),
    "plot_roll_pitch": lambda: platform_plots.plot_roll_pitch(
        {p: _log() for p in PLANNERS}, "ball"
    ),
    "plot_footholds": lambda: platform_plots.plot_footholds(
        _field(), {p: _footholds() for p in PLANNERS}, "ball"
    ),
    "plot_condition_bars": lambda: platform_plots.plot_condition_bars(_summary()),
    "plot_speed_slips": lambda: platform_plots.plot_speed_slips(_summary()),
    "plot_alpha_d_tradeoff": lambda: platform_plots.plot_alpha_d_tradeoff(_sweep()),
    "plot_snapshots": lambda: platform_plots.plot_snapshots(_field(), _log(), _footholds(), 2),
    "plot_tilt_against_cost": lambda: platform_plots.plot_tilt_against_cost(_step_rows()),
}


def _step_rows() -> pd.DataFrame:
    rng = _rng()
    return pd.DataFrame(
        [
            {
                "foot": foot,
                "planner": planner,
                "j_e_touchdown": rng.uniform(5, 30),
                "tilt_residual_deg": rng.uniform(0, 3),
            }
            for foot in ("ball", "soft")
            for planner in PLANNERS
            for _ in range(5)
        ]
    )


def _sweep() -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "alpha_d": a,
                "foot": foot,
                "planner": planner,
                "runs": 2,
                "crossed": 1,
                "stuck": 1,
                "fell": 0,
                "mean_speed_mps": 0.03,
                "max_abs_roll_deg": 3.0 + a / 100,
                "max_abs_pitch_deg": 2.0,
            }
            for a in (2.2, 35.0, 70.0)
            for foot in ("ball", "soft")
            for planner in PLANNERS
        ]
    )


@pytest.mark.parametrize("name", sorted(CASES))
def test_plot_returns_figure(name):
    fig = CASES[name]()
    assert isinstance(fig, Figure)
    assert fig.axes


def test_cases_cover_every_public_plot():
    modules = (foot_plots, dataset_plots, network_plots, platform_plots)
    public = {
        n for m in modules for n in dir(m) if n.startswith("plot_") and callable(getattr(m, n))
    }
    assert public == set(CASES)


def test_save_figure_writes_png(tmp_path):
    fig, ax = plt.subplots()
    top_down(ax, _patch(), RES)
    path = save_figure(fig, tmp_path / "map.png", dpi=30)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_top_down_extent_is_the_maps_border():
    _, ax = plt.subplots()
    im = top_down(ax, np.zeros((4, 6)), 0.5)
    assert im.get_extent() == [-1.5, 1.5, -1.0, 1.0]  # y (columns) then x (rows)
    assert ax.xaxis_inverted()  # y points left


def test_planner_choices_marks_the_chosen_cells():
    choices = _choices()
    fig = network_plots.plot_planner_choices(_labels()[0].astype(np.float64), choices, (8, 8), RES)
    ax = fig.axes[0]  # first patch, ball foot
    marked = {(line.get_xdata()[0], line.get_ydata()[0]) for line in ax.lines}
    for planner in PLANNERS:
        x, y = cell_position(choices[(planner, "ball")][0], (N, N), RES)
        assert (y, x) in marked


def test_sample_labels_grey_out_infeasible_cells():
    inputs, labels = _labels()
    labels["ball"][0, 0, 0] = INFEASIBLE
    fig = dataset_plots.plot_sample_labels(inputs, labels, RES)
    shown = fig.axes[1].images[0].get_array()
    assert np.ma.is_masked(shown[0, 0]) or np.isnan(shown[0, 0])


def _legend_colours(fig: Figure) -> dict[str, tuple[float, ...]]:
    """Legend label -> RGBA of its handle, over the figure's and its axes' legends."""
    legends = [*fig.legends, *(ax.get_legend() for ax in fig.axes if ax.get_legend())]
    colours = {}
    for legend in legends:
        for handle, text in zip(legend.legend_handles, legend.get_texts(), strict=True):
            colour = handle.get_color() if isinstance(handle, Line2D) else handle.get_facecolor()
            colours[text.get_text()] = tuple(to_rgba_array(colour)[0])
    return colours


def test_each_planner_has_one_colour_in_every_figure():
    figures = {
        "fig9": network_plots.plot_planner_choices(
            _labels()[0].astype(np.float64), _choices(), (8, 8), RES
        ),
        "roll_pitch": platform_plots.plot_roll_pitch({p: _log() for p in PLANNERS}, "ball"),
        "footholds": platform_plots.plot_footholds(
            _field(), {p: _footholds() for p in PLANNERS}, "ball"
        ),
        "bars": platform_plots.plot_condition_bars(_summary()),
        "tradeoff": platform_plots.plot_alpha_d_tradeoff(_sweep()),
        "tilt_against_cost": platform_plots.plot_tilt_against_cost(_step_rows()),
    }
    for name, fig in figures.items():
        colours = _legend_colours(fig)
        for planner in PLANNERS:
            label = PLANNER_LABELS[planner]
            assert label in colours, (name, label)
            assert colours[label] == to_rgba(PLANNER_COLOURS[planner]), (name, planner)
    # Fig. 9's markers themselves, not only its legend
    ax = figures["fig9"].axes[0]
    drawn = {line.get_label(): to_rgba(line.get_color()) for line in ax.lines}
    for planner in PLANNERS:
        assert drawn[PLANNER_LABELS[planner]] == to_rgba(PLANNER_COLOURS[planner])
