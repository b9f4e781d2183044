"""Figures of the platform runs (notebook 06): walk snapshots (Figs. 10, 13), base roll and pitch
over distance (Figs. 11, 14), the chosen footholds (Figs. 12, 15), the platform itself, and the
summaries per foot and planner beside the paper's numbers (:data:`replicate.paper.PLATFORM`).

Each planner is drawn in its :data:`replicate.plots.PLANNER_COLOURS`.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.image import AxesImage

from replicate.paper import PLATFORM
from replicate.plots import PLANNER_COLOURS, PLANNER_LABELS
from replicate.sim.metrics import smoothed_over_distance
from replicate.sim.world import (
    PLATFORM_LENGTH,
    PLATFORM_START,
    PLATFORM_WIDTH,
    Heightfield,
    measured_section,
)

__all__ = [
    "plot_alpha_d_tradeoff",
    "plot_condition_bars",
    "plot_footholds",
    "plot_platform",
    "plot_roll_pitch",
    "plot_snapshots",
    "plot_speed_slips",
    "plot_tilt_against_cost",
]


def _field_image(
    ax: Axes,
    field: Heightfield,
    xlim: tuple[float, float] | None = None,
    ylim: tuple[float, float] | None = None,
) -> AxesImage:
    (xa, xb), (ya, yb) = field.extent
    r = field.resolution
    image = ax.imshow(
        field.heights.T,
        origin="lower",
        extent=(xa - r / 2, xb + r / 2, ya - r / 2, yb + r / 2),
        cmap="terrain",
        vmin=-0.06,
        vmax=0.08,  # the platform rises to 6 cm (replicate.sim.world.DESIGN)
    )
    if xlim:
        ax.set_xlim(*xlim)
    if ylim:
        ax.set_ylim(*ylim)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    return image


def plot_platform(field: Heightfield) -> Figure:
    """The platform heightfield, top down, its measured section (features, no level step)
    framed and the step section after it named."""
    fig, ax = plt.subplots(figsize=(9, 3.6))
    image = _field_image(ax, field)
    fig.colorbar(image, ax=ax, label="height [m]", shrink=0.8)
    ax.plot([0], [0], "k*", ms=10, label="start (base)")
    (xa, xb), half = measured_section(), PLATFORM_WIDTH / 2
    ax.plot([xa, xb, xb, xa, xa], [-half, -half, half, half, -half], "k--", lw=0.8)
    ax.text((xa + xb) / 2, half + 0.05, "measured section", ha="center", va="bottom", fontsize=8)
    end = PLATFORM_START + PLATFORM_LENGTH
    ax.text((xb + end) / 2, half + 0.05, "steps", ha="center", va="bottom", fontsize=8)
    ax.legend(loc="upper left")
    ax.set_title("Terrain platform (seeded): hollows, bumps, ridges, rims and holes; then steps")
    fig.tight_layout()
    return fig


def plot_roll_pitch(logs: dict[str, pd.DataFrame], foot: str, window: float = 0.1) -> Figure:
    """Base roll and pitch over travelled distance, per planner (Figs. 11, 14): the moving
    average over ``window`` metres bold, the raw signal faint."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for planner, log in logs.items():
        walking = log[log["phase"] != "settle"]
        d = walking["travelled"].to_numpy()
        colour = PLANNER_COLOURS.get(planner, "k")
        for ax, key in zip(axes, ("roll", "pitch"), strict=True):
            values = np.degrees(walking[key].to_numpy())
            ax.plot(d, values, color=colour, alpha=0.15, lw=0.6)
            grid, smooth = smoothed_over_distance(d, values, window)
            ax.plot(grid, smooth, color=colour, lw=1.8, label=PLANNER_LABELS.get(planner, planner))
    axes[0].set_ylabel("roll [deg]")
    axes[1].set_ylabel("pitch [deg]")
    axes[1].set_xlabel("travelled distance [m]")
    axes[0].legend(loc="upper right", ncol=3, fontsize=8)
    axes[0].set_title(f"{foot} feet: base roll and pitch ({window:.2f} m moving average)")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_footholds(field: Heightfield, footholds: dict[str, pd.DataFrame], foot: str) -> Figure:
    """Planned footholds of each planner on the terrain (Figs. 12, 15)."""
    fig, ax = plt.subplots(figsize=(9, 3.6))
    xs = np.concatenate([f["planned_x"].to_numpy() for f in footholds.values()] or [np.zeros(1)])
    _field_image(ax, field, xlim=(min(-0.6, xs.min() - 0.2), xs.max() + 0.3), ylim=(-0.6, 0.6))
    for planner, table in footholds.items():
        ax.scatter(
            table["planned_x"],
            table["planned_y"],
            s=14,
            color=PLANNER_COLOURS.get(planner, "k"),
            edgecolor="white",
            linewidth=0.4,
            label=PLANNER_LABELS.get(planner, planner),
        )
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"{foot} feet: footholds chosen on the same platform")
    fig.tight_layout()
    return fig


def plot_condition_bars(summary: pd.DataFrame) -> Figure:
    """Mean max |roll| and |pitch| per foot and planner with 95 % intervals, paper beside."""
    feet = list(dict.fromkeys(summary["foot"]))
    planners = list(dict.fromkeys(summary["planner"]))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    width = 0.8 / max(1, len(planners))
    for ax, key in zip(axes, ("roll", "pitch"), strict=True):
        column = f"max_abs_{key}_deg"
        for p_index, planner in enumerate(planners):
            rows = summary[summary["planner"] == planner].set_index("foot")
            x = np.arange(len(feet)) + (p_index - (len(planners) - 1) / 2) * width
            means = np.array([rows.loc[f, column] if f in rows.index else np.nan for f in feet])
            low = np.array(
                [rows.loc[f, f"{column}_ci95"][0] if f in rows.index else np.nan for f in feet]
            )
            high = np.array(
                [rows.loc[f, f"{column}_ci95"][1] if f in rows.index else np.nan for f in feet]
            )
            err = np.vstack([means - low, high - means])
            ax.bar(
                x,
                means,
                width,
                yerr=np.where(np.isfinite(err), err, 0),
                capsize=3,
                color=PLANNER_COLOURS.get(planner, "grey"),
                label=PLANNER_LABELS.get(planner, planner),
            )
        for f_index, foot in enumerate(feet):
            paper = PLATFORM.get(foot)
            if paper:
                for who, marker in (("ours", "v"), ("baseline", "^")):
                    ax.plot(f_index, paper[who][key], marker, color="k", ms=7, mfc="none")
        ax.set_xticks(np.arange(len(feet)), feet)
        ax.set_title(f"max |{key}| (moving average); paper: v ours, ^ baseline")
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("degrees")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_speed_slips(summary: pd.DataFrame) -> Figure:
    """Mean speed, mean of the largest stance slip, travelled distance, and stuck / fallen runs."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    labels = [f"{f}\n{p}" for f, p in zip(summary["foot"], summary["planner"], strict=True)]
    colours = [PLANNER_COLOURS.get(p, "grey") for p in summary["planner"]]
    x = np.arange(len(summary))
    axes[0].bar(x, summary["mean_speed_mps"], color=colours)
    axes[0].set_ylabel("mean speed [m/s]")
    axes[1].bar(x, 100 * summary["max_slip_m"], color=colours)
    axes[1].set_ylabel("largest stance slip, mean over runs [cm]")
    axes[2].bar(x, summary["travelled_m"], color=colours)
    for i, (stuck, falls, runs) in enumerate(
        zip(summary["stuck"], summary["falls"], summary["runs"], strict=True)
    ):
        axes[2].text(i, 0.05, f"{stuck} stuck\n{falls} fell\nof {runs}", ha="center", fontsize=7)
    axes[2].set_ylabel("travelled [m]")
    for ax in axes:
        ax.set_xticks(x, labels, fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def plot_tilt_against_cost(footholds: pd.DataFrame) -> Figure:
    """Per step, the tilt residual (the base's largest roll or pitch off free_gait's prediction
    from the four feet during that stance) against the walking foot's ``J_e`` at its
    touchdown, one panel per foot, coloured by planner. ``footholds``: the runs' rows with
    ``foot`` and ``planner`` columns."""
    feet = list(dict.fromkeys(footholds["foot"]))
    fig, axes = plt.subplots(1, len(feet), figsize=(4 * len(feet), 3.4), squeeze=False)
    for ax, foot in zip(axes[0], feet, strict=True):
        rows = footholds[footholds["foot"] == foot]
        for planner, group in rows.groupby("planner", sort=False):
            ax.scatter(
                group["j_e_touchdown"],
                group["tilt_residual_deg"],
                s=6,
                color=PLANNER_COLOURS.get(planner, "grey"),
                label=PLANNER_LABELS.get(planner, planner),
            )
        ax.set_title(f"{foot} feet")
        ax.set_xlabel("J_e at touchdown [levels]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("tilt residual during the stance [deg]")
    axes[0, -1].legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_snapshots(
    field: Heightfield, log: pd.DataFrame, footholds: pd.DataFrame, n: int = 4
) -> Figure:
    """A walk as a sequence of top-down snapshots (Figs. 10, 13, drawn with matplotlib): the
    base's path so far, its position, and each leg's latest foothold."""
    walking = log[log["phase"] != "settle"]
    times = np.linspace(walking["t"].iloc[0], walking["t"].iloc[-1], n)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.2))
    for ax, t in zip(np.atleast_1d(axes), times, strict=True):
        row = walking.iloc[int(np.searchsorted(walking["t"].to_numpy(), t, side="right")) - 1]
        x, y = float(row["x"]), float(row["y"])
        _field_image(ax, field, xlim=(x - 0.6, x + 0.6), ylim=(y - 0.6, y + 0.6))
        path = walking[walking["t"] <= t]
        ax.plot(path["x"], path["y"], "k-", lw=1)
        yaw = float(row["yaw"])
        corners = np.array(
            [[0.29, 0.15], [0.29, -0.15], [-0.29, -0.15], [-0.29, 0.15], [0.29, 0.15]]
        )
        rotation = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        body = corners @ rotation.T + [x, y]
        ax.plot(body[:, 0], body[:, 1], "k-", lw=1.5)
        done = footholds[footholds["t"] <= t]
        latest = done.groupby("leg").tail(1)
        ax.scatter(latest["touchdown_x"], latest["touchdown_y"], c="red", s=20, zorder=3)
        roll, pitch = np.degrees(row["roll"]), np.degrees(row["pitch"])
        ax.set_title(f"t = {t:.1f} s, roll {roll:+.1f}, pitch {pitch:+.1f} deg", fontsize=8)
    fig.tight_layout()
    return fig


def plot_alpha_d_tradeoff(sweep: pd.DataFrame) -> Figure:
    """The trade-off the paper names for eq. 2's weight (not plotted there): per foot (columns),
    max |roll| and |pitch| (moving average), mean speed and the share of runs that did not cross
    (fell or stuck), against ``alpha_d`` [classes per metre] for each planner (the baseline has
    no distance term: flat)."""
    feet = list(dict.fromkeys(sweep["foot"]))
    measures = (
        ("max_abs_roll_deg", "max |roll| [deg]"),
        ("max_abs_pitch_deg", "max |pitch| [deg]"),
        ("mean_speed_mps", "mean speed [m/s]"),
        ("failed_share", "runs not crossing"),
    )
    data = sweep.assign(failed_share=1.0 - sweep["crossed"] / sweep["runs"])
    values = sorted(set(sweep["alpha_d"]))
    fig, axes = plt.subplots(
        len(measures), len(feet), figsize=(3.6 * len(feet), 8.5), sharex=True, squeeze=False
    )
    for column, foot in enumerate(feet):
        for planner, rows in data[data["foot"] == foot].groupby("planner", sort=False):
            rows = rows.sort_values("alpha_d")
            for row, (key, _) in enumerate(measures):
                axes[row, column].plot(
                    rows["alpha_d"],
                    rows[key],
                    "o-" if planner != "baseline" else "--",
                    color=PLANNER_COLOURS.get(planner, "grey"),
                    label=PLANNER_LABELS.get(planner, planner),
                )
        axes[0, column].set_title(f"{foot} feet")
        axes[-1, column].set_xlabel("alpha_d [classes / m]")
        axes[-1, column].set_xscale("log")
        axes[-1, column].set_xticks(values, [f"{v:g}" for v in values])
        axes[-1, column].minorticks_off()
    for row, (_, label) in enumerate(measures):
        axes[row, 0].set_ylabel(label)
        for ax in axes[row]:
            ax.grid(alpha=0.3)
    axes[-1, 0].set_ylim(-0.05, 1.05)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("alpha_d: following the reference (large) vs choosing footholds (small)")
    fig.tight_layout()
    return fig
