"""Figures of the network (notebooks 04, 05): the training curves (Fig. 7), the RMSE heatmap over
the (C_p, C_r) grid (Fig. 8), the foothold regret, and the planners' choices on test patches
(Fig. 9, each planner in its :data:`replicate.plots.PLANNER_COLOURS`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from replicate.maps import cell_position
from replicate.plots import PLANNER_COLOURS, PLANNER_LABELS, top_down

__all__ = [
    "plot_contrast",
    "plot_planner_choices",
    "plot_regret",
    "plot_reliability",
    "plot_rmse_heatmap",
    "plot_training_curves",
]


def plot_training_curves(history: pd.DataFrame) -> Figure:
    """Fig. 7: validation accuracy over epochs (and eq. 13's validation RMSE, which selects
    ``best.pt``, where the history has it), and the training and validation losses."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    a.plot(history["epoch"], history["val_accuracy"], "o-", color="tab:blue")
    a.set_xlabel("epoch")
    a.set_ylabel("validation accuracy", color="tab:blue")
    a.set_title("Fig. 7: validation accuracy")
    a.grid(alpha=0.3)
    if "val_rmse" in history:
        r = a.twinx()
        r.plot(history["epoch"], history["val_rmse"], "s--", color="tab:red")
        best = history["val_rmse"].idxmin()
        r.plot(history["epoch"][best], history["val_rmse"][best], "k*", ms=12, label="best.pt")
        r.set_ylabel("validation RMSE (eq. 13) [classes]", color="tab:red")
        r.legend(loc="center right")
        a.set_title("Fig. 7: validation accuracy and RMSE")
    b.plot(history["epoch"], history["train_loss"], "o-", label="training")
    b.plot(history["epoch"], history["val_loss"], "o-", label="validation")
    b.set_xlabel("epoch")
    b.set_ylabel("loss (eq. 11, ordinal)")
    b.legend()
    b.grid(alpha=0.3)
    return fig


def plot_rmse_heatmap(
    grid: Sequence[tuple[float, float, bool, float]],
    sweep: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    limit: float = 2.4,
) -> Figure:
    """Fig. 8: RMSE (eq. 13, classes) over the (C_p, C_r) grid, trained (filled) and unseen
    (open) feet marked; optionally the finer sweep ``(cp (n,), cr (m,), rmse (n, m))`` beside it."""
    panels = 2 if sweep is not None else 1
    fig, axes = plt.subplots(
        1, panels, figsize=(5.2 * panels, 4.6), layout="constrained", squeeze=False
    )
    values = np.array([g[3] for g in grid])
    vmax = max(1.0, float(np.nanmax(values)))
    if sweep is not None:
        vmax = max(vmax, float(np.nanmax(sweep[2])))
    ax = axes[0, 0]
    cps = sorted({g[0] for g in grid})
    crs = sorted({g[1] for g in grid})
    image = np.full((len(cps), len(crs)), np.nan)
    for cp, cr, _, value in grid:
        image[cps.index(cp), crs.index(cr)] = value
    step = cps[1] - cps[0] if len(cps) > 1 else 1.0
    extent = [crs[0] - step / 2, crs[-1] + step / 2, cps[0] - step / 2, cps[-1] + step / 2]
    im = ax.imshow(image, origin="lower", extent=extent, cmap="viridis", vmin=0, vmax=vmax)
    for cp, cr, trained, value in grid:
        ax.scatter(cr, cp, s=40, marker="o", facecolors="w" if trained else "none", edgecolors="w")
        ax.text(
            cr, cp - 0.3 * step, f"{value:.2f}", ha="center", va="center", color="w", fontsize=7
        )
    ax.set_xlabel("$C_r$ [1/m]")
    ax.set_ylabel("$C_p$ [1/m]")
    ax.set_title("RMSE per foot (filled: trained, open: unseen)")
    if sweep is not None:
        cp, cr, rmse = sweep
        ax2 = axes[0, 1]
        s = cp[1] - cp[0]
        ax2.imshow(
            rmse,
            origin="lower",
            extent=[cr[0] - s / 2, cr[-1] + s / 2, cp[0] - s / 2, cp[-1] + s / 2],
            cmap="viridis",
            vmin=0,
            vmax=vmax,
        )
        ax2.set_xlabel("$C_r$ [1/m]")
        ax2.set_ylabel("$C_p$ [1/m]")
        ax2.set_title("finer sweep (analytic labels, the same patches)")
        for x in np.arange(-limit, limit + 1e-9, 1.2):
            ax2.axvline(x, color="w", lw=0.3, alpha=0.5)
            ax2.axhline(x, color="w", lw=0.3, alpha=0.5)
    fig.colorbar(im, ax=list(axes.ravel()), label="RMSE [classes]")
    return fig


def plot_regret(regrets: Mapping[str, np.ndarray], distances: Mapping[str, np.ndarray]) -> Figure:
    """Distributions of the foothold regret [classes] and of the choice distance [m] per foot."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    for name, values in regrets.items():
        finite = values[np.isfinite(values)]
        a.hist(finite, bins=30, histtype="step", label=name)
    a.set_xlabel("regret [classes]")
    a.set_ylabel("patches")
    a.legend()
    for name, values in distances.items():
        b.hist(values[np.isfinite(values)], bins=30, histtype="step", label=name)
    b.set_xlabel("distance between CNN and analytic footholds [m]")
    b.legend()
    return fig


def plot_planner_choices(
    patches: np.ndarray,
    choices: Mapping[tuple[str, str], list[tuple[int, int]]],
    nominal: tuple[int, int],
    resolution: float = 0.02,
    count: int = 3,
) -> Figure:
    """Fig. 9-style: patches (rows) by foot (columns), each planner's foothold marked.

    ``choices`` maps ``(planner, foot)`` to one cell per patch; each planner is drawn in its
    :data:`~replicate.plots.PLANNER_COLOURS` and named by :data:`~replicate.plots.PLANNER_LABELS`.
    """
    planners = sorted({p for p, _ in choices})
    feet = list(dict.fromkeys(f for _, f in choices))
    markers = dict(zip(planners, ["o", "s", "^", "D"], strict=False))
    n = min(count, len(patches))
    fig, axes = plt.subplots(
        n, len(feet), figsize=(3.6 * len(feet), 3.4 * n), layout="constrained", squeeze=False
    )
    shape = patches.shape[1:]
    nx, ny = cell_position(nominal, shape, resolution)
    for r in range(n):
        for c, foot in enumerate(feet):
            ax = axes[r, c]
            top_down(ax, patches[r].astype(np.float32), resolution, cmap="terrain")
            ax.plot(ny, nx, "+", color="k", markersize=12)
            for p in planners:
                x, y = cell_position(choices[(p, foot)][r], shape, resolution)
                ax.plot(
                    y,
                    x,
                    markers[p],
                    color=PLANNER_COLOURS.get(p, "k"),
                    markerfacecolor="none",
                    markersize=9,
                    mew=2,
                    label=PLANNER_LABELS.get(p, p) if (r, c) == (0, 0) else None,
                )
            if r == 0:
                ax.set_title(f"{foot} foot")
            ax.set_xlabel("")
            ax.set_ylabel("")
    fig.legend(loc="outside lower center", ncols=len(planners) + 1)
    return fig


def plot_reliability(curves: Mapping[str, object]) -> Figure:
    """Reliability curves (issue 38): the mean true class against the network's expected class
    per bin, one line per named :class:`replicate.calibration.ReliabilityCurve`, the diagonal
    (calibrated) dashed; below, the cells per bin."""
    fig, (top, bottom) = plt.subplots(
        2, 1, figsize=(5.5, 6), sharex=True, gridspec_kw={"height_ratios": (3, 1)}
    )
    high = 0.0
    for name, curve in curves.items():
        top.plot(curve.expected, curve.true, marker=".", label=f"{name} (gap {curve.gap():.2f})")
        bottom.semilogy(curve.expected, curve.cells, marker=".", label=name)
        high = max(high, float(np.max(curve.expected)), float(np.max(curve.true)))
    top.plot([0, high], [0, high], "k--", lw=0.8, label="calibrated")
    top.set_ylabel("mean true class")
    top.legend(fontsize=8)
    bottom.set_xlabel("expected class (the CNN's cost)")
    bottom.set_ylabel("cells")
    fig.tight_layout()
    return fig


def plot_contrast(summaries: Mapping[str, Mapping[str, Mapping[str, object]]]) -> Figure:
    """The CNN against the oracle per foot (issue 38), one group per set of maps (``"test"``,
    ``"platform"``): left, the median spread ratio within 5 and 10 cm of the nominal and the
    median slope, with their 95 % intervals (1 = the oracle's contrast); right, the share of the
    oracle's J_e gain over the baseline the CNN realises, with its interval (1 = all of it)."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    measures = ("spread_ratio_5cm", "spread_ratio_10cm", "slope")
    groups = [(where, foot) for where, feet in summaries.items() for foot in feet]
    x = np.arange(len(groups))
    width = 0.8 / len(measures)
    for k, measure in enumerate(measures):
        values = np.array([summaries[w][f][measure] for w, f in groups], dtype=float)
        err = np.abs(values[:, 1:].T - values[:, 0])
        left.bar(x + (k - 1) * width, values[:, 0], width, yerr=err, capsize=2, label=measure)
    share = np.array([summaries[w][f]["realised_share"] for w, f in groups], dtype=float)
    err = np.abs(share[:, 1:].T - share[:, 0])
    right.bar(x, share[:, 0], 0.6, yerr=np.nan_to_num(err), capsize=3, color="tab:purple")
    labels = [f"{foot}\n{where}" for where, foot in groups]
    for ax in (left, right):
        ax.set_xticks(x, labels, fontsize=8)
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
    right.axhline(2 / 3, color="tab:red", lw=0.8, ls=":", label="two thirds")
    left.set_ylabel("CNN / oracle")
    left.legend(fontsize=8)
    right.set_ylabel("share of the oracle's J_e gain realised")
    right.legend(fontsize=8)
    fig.tight_layout()
    return fig
