"""The alpha_d study's figure (notebook 07): every measure against alpha_d per foot, each planner
with its 95 % intervals, the baseline (no distance term) as a band."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from replicate.plots import PLANNER_COLOURS, PLANNER_LABELS
from replicate.study.analysis import MEASURES

__all__ = [
    "plot_alpha_d_study",
]


def plot_alpha_d_study(summary: pd.DataFrame) -> Figure:
    """Rows: :data:`~replicate.study.analysis.MEASURES` and the share of runs that crossed;
    columns: feet. Each planner with a distance term is a line over alpha_d [classes per metre]
    (log axis) with its 95 % interval per point; the baseline is its mean (dashed) and interval
    (shaded) across the whole axis."""
    feet = list(dict.fromkeys(summary["foot"]))
    rows = [*MEASURES, ("crossed_share", "runs that crossed")]
    data = summary.assign(crossed_share=summary["crossed"] / summary["runs"])
    aware = data[data["planner"] != "baseline"]
    values = sorted(set(aware["alpha_d"].dropna()))
    fig, axes = plt.subplots(
        len(rows),
        len(feet),
        figsize=(3.6 * len(feet), 2.0 * len(rows)),
        sharex=True,
        squeeze=False,
    )
    for column, foot in enumerate(feet):
        for row, (key, _) in enumerate(rows):
            ax = axes[row, column]
            base = data[(data["foot"] == foot) & (data["planner"] == "baseline")]
            for item in base.itertuples():
                mean = getattr(item, key)
                ax.axhline(
                    mean,
                    ls="--",
                    color=PLANNER_COLOURS.get("baseline", "grey"),
                    label=PLANNER_LABELS.get("baseline", "baseline"),
                )
                low, high = (getattr(item, f"{key}_{s}", np.nan) for s in ("low", "high"))
                if np.isfinite(low) and np.isfinite(high):
                    ax.axhspan(low, high, color=PLANNER_COLOURS.get("baseline", "grey"), alpha=0.15)
            for planner, group in aware[aware["foot"] == foot].groupby("planner", sort=False):
                group = group.sort_values("alpha_d")
                y = group[key].to_numpy(float)
                if f"{key}_low" in group:
                    low = y - group[f"{key}_low"].to_numpy(float)
                    high = group[f"{key}_high"].to_numpy(float) - y
                    err = np.nan_to_num(np.vstack([low, high]))
                else:
                    err = None
                ax.errorbar(
                    group["alpha_d"],
                    y,
                    yerr=err,
                    fmt="o-",
                    capsize=3,
                    ms=4,
                    color=PLANNER_COLOURS.get(planner, "grey"),
                    label=PLANNER_LABELS.get(planner, planner),
                )
            ax.grid(alpha=0.3)
        axes[0, column].set_title(f"{foot} feet")
        axes[-1, column].set_xlabel("alpha_d [classes / m]")
        if values:
            axes[-1, column].set_xscale("log")
            axes[-1, column].set_xticks(values, [f"{v:g}" for v in values])
            axes[-1, column].minorticks_off()
    for row, (_, label) in enumerate(rows):
        axes[row, 0].set_ylabel(label, fontsize=8)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    axes[0, 0].legend(unique.values(), unique.keys(), fontsize=7)
    fig.suptitle("alpha_d study: means with 95 % intervals; baseline as a band")
    fig.tight_layout()
    return fig
