"""Figures of the grip bench (notebook 08, issue 41): grip against J_e per foot, and the grip
study's arms (per mu and foot, each planner against the baseline).

Values held at the bench's cap (``inf``) are drawn at the top of their panel as open triangles.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from replicate.plots import PLANNER_COLOURS, PLANNER_LABELS

__all__ = ["plot_grip_against_je", "plot_grip_study"]

#: One colour per bench friction, one marker per engine.
MU_COLOURS = {0.4: "tab:orange", 0.8: "tab:blue", 0.3: "tab:red"}
ENGINE_MARKERS = {"pybullet": "o", "mujoco": "s"}
GRIP_LABELS = {
    "slide_ratio": "slide ratio (force / load)",
    "tip_moment_nm": "tip moment [N m]",
}


def plot_grip_against_je(cells: pd.DataFrame) -> Figure:
    """Per foot (columns), the slide ratio and the tip moment (rows) of every benched cell
    against its ``a_e J_e`` [levels], one colour per mu and one marker per engine."""
    feet = list(dict.fromkeys(cells["foot"]))
    fig, axes = plt.subplots(
        2, len(feet), figsize=(2.6 * len(feet), 5.6), squeeze=False, sharex=True
    )
    for col, foot in enumerate(feet):
        group = cells[cells["foot"] == foot]
        for row, grip in enumerate(GRIP_LABELS):
            ax = axes[row, col]
            values = group[grip].to_numpy(float)
            finite = values[np.isfinite(values)]
            top = 1.05 * (finite.max() if finite.size else 1.0) + 1e-9
            for (engine, mu), part in group.groupby(["engine", "mu"]):
                y = part[grip].to_numpy(float)
                held = np.isposinf(y)
                style = {"color": MU_COLOURS.get(float(mu), "0.4"), "s": 10, "alpha": 0.6}
                marker = ENGINE_MARKERS.get(engine, "o")
                ax.scatter(part["j_e"][~held], y[~held], marker=marker, **style)
                ax.scatter(
                    part["j_e"][held],
                    np.full(held.sum(), top),
                    marker="^",
                    facecolors="none",
                    edgecolors=style["color"],
                    s=14,
                )
            ax.set_ylim(bottom=0, top=top * 1.05)
            if finite.size and not finite.any():  # the ball's tip moment: 0 by the contact model
                ax.set_ylim(0, 1)
                ax.text(0.5, 0.5, "0: point contact", transform=ax.transAxes, ha="center")
            if row == 0:
                ax.set_title(foot, fontsize=9)
            if col == 0:
                ax.set_ylabel(GRIP_LABELS[grip])
            if row == 1:
                ax.set_xlabel("a_e J_e at the cell [levels]")
    handles = [
        plt.Line2D(
            [],
            [],
            ls="",
            marker=ENGINE_MARKERS.get(e, "o"),
            color=MU_COLOURS.get(m, "0.4"),
            label=f"{e}, mu {m:g}",
        )
        for e, m in sorted(
            {(e, float(m)) for e, m in zip(cells["engine"], cells["mu"], strict=True)}
        )
    ]
    fig.legend(handles=handles, loc="upper center", ncol=len(handles), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return fig


def plot_grip_study(differences: pd.DataFrame, measure: str, label: str) -> Figure:
    """Per foot (panels): each planner's mean ``measure`` minus the baseline's with its 95 %
    interval, against the foot-terrain mu (``differences``: :func:`replicate.study.grip.
    planner_differences`)."""
    rows = differences[differences["measure"] == measure]
    feet = list(dict.fromkeys(rows["foot"]))
    fig, axes = plt.subplots(
        1, max(1, len(feet)), figsize=(3.4 * max(1, len(feet)), 3.2), squeeze=False, sharey=True
    )
    for ax, foot in zip(axes[0], feet, strict=False):
        part = rows[rows["foot"] == foot]
        for k, (planner, arm) in enumerate(part.groupby("planner", sort=False)):
            x = arm["friction"].to_numpy(float) + (k - 0.5) * 0.012
            y = arm["difference"].to_numpy(float)
            err = np.vstack([y - arm["low"].to_numpy(float), arm["high"].to_numpy(float) - y])
            ax.errorbar(
                x,
                y,
                yerr=err,
                fmt="o",
                capsize=3,
                color=PLANNER_COLOURS.get(planner),
                label=PLANNER_LABELS.get(planner, planner),
            )
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_title(foot)
        ax.set_xlabel("foot-terrain mu")
    axes[0, 0].set_ylabel(f"{label}: planner - baseline")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig
