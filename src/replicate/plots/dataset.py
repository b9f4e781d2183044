"""Figures of the dataset (notebooks 02, 03): the world map, sample labels, the label distribution
per foot, and the label histograms before and after rebalancing (Fig. 6).

Labels are on the scale of :mod:`replicate.labels`: levels ``0 .. MAX_LEVEL`` are feasible, level
``INFEASIBLE`` is drawn grey.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from replicate.labels import FEASIBLE_LEVELS, INFEASIBLE, LEVELS, MAX_LEVEL, infeasible_share
from replicate.plots import LEVEL_CMAP, top_down
from replicate.terrain import TILE_KINDS

__all__ = [
    "plot_fig6",
    "plot_foot_level_distributions",
    "plot_sample_labels",
    "plot_world_map",
]


def plot_world_map(heights: np.ndarray, kinds: np.ndarray, resolution: float = 0.02) -> Figure:
    """The world map, heights above the ground, with each tile's kind written on it."""
    fig, ax = plt.subplots(figsize=(8.5, 7.5), layout="constrained")
    extent_m = heights.shape[0] * resolution
    im = ax.imshow(
        heights.T, origin="lower", cmap="terrain", extent=[0, extent_m, 0, extent_m], vmin=-0.07
    )
    tile = extent_m / kinds.shape[0]
    for a in range(kinds.shape[0]):
        for b in range(kinds.shape[1]):
            ax.text(
                (a + 0.5) * tile,
                (b + 0.5) * tile,
                TILE_KINDS[kinds[a, b]],
                ha="center",
                va="center",
                fontsize=7,
                color="k",
                bbox={"boxstyle": "round", "fc": "w", "alpha": 0.6, "lw": 0},
            )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"World map {extent_m:.0f} m x {extent_m:.0f} m at {resolution} m")
    fig.colorbar(im, ax=ax, label="height above the ground [m]")
    return fig


def plot_sample_labels(
    inputs: np.ndarray,
    labels: Mapping[str, np.ndarray],
    resolution: float = 0.02,
) -> Figure:
    """Rows: sample patches; columns: the patch, then its label levels for each named foot.

    ``inputs`` is ``(n, 40, 40)``; ``labels`` maps a foot name to ``(n, 40, 40)`` uint8 levels;
    level :data:`~replicate.labels.INFEASIBLE` (255) is grey.
    """
    n = len(inputs)
    cols = 1 + len(labels)
    feasible = np.concatenate([lab[lab <= MAX_LEVEL] for lab in labels.values()])
    vmax = int(feasible.max()) if feasible.size else MAX_LEVEL  # contrast: the shown levels only
    fig, axes = plt.subplots(
        n, cols, figsize=(3.1 * cols, 3.0 * n), layout="constrained", squeeze=False
    )
    for r in range(n):
        im = top_down(axes[r, 0], inputs[r].astype(np.float32), resolution, cmap="terrain")
        fig.colorbar(im, ax=axes[r, 0], shrink=0.8)
        for c, (name, lab) in enumerate(labels.items(), start=1):
            shown = np.where(lab[r] == INFEASIBLE, np.nan, lab[r].astype(float))
            im = top_down(axes[r, c], shown, resolution, cmap=LEVEL_CMAP, vmin=0, vmax=vmax)
            if r == 0:
                axes[r, c].set_title(f"label, {name}")
        if r == 0:
            axes[r, 0].set_title("patch, height rel. hip [m]")
    fig.colorbar(
        im, ax=list(axes[:, -1]), shrink=0.5, label=f"cost level (grey: {INFEASIBLE}, infeasible)"
    )
    for ax in axes.ravel():
        ax.set_xlabel("")
        ax.set_ylabel("")
    return fig


def plot_foot_level_distributions(level_counts: Mapping[str, np.ndarray]) -> Figure:
    """Distribution of the feasible levels per foot (each normalised), infeasible share noted."""
    fig, ax = plt.subplots(figsize=(8, 4.2), layout="constrained")
    levels = np.arange(FEASIBLE_LEVELS)
    for name, counts in level_counts.items():
        feasible = counts[:FEASIBLE_LEVELS]
        share = infeasible_share(counts)
        ax.plot(levels, feasible / max(feasible.sum(), 1), label=f"{name} (infeasible {share:.0%})")
    ax.set_xlabel(f"cost level (0 best ... {MAX_LEVEL} worst feasible)")
    ax.set_ylabel("fraction of feasible cells")
    ax.set_yscale("log")
    ax.legend(fontsize=7, ncols=2)
    ax.set_title("Label distribution per foot")
    return fig


def plot_fig6(
    level_counts: np.ndarray, lower: Sequence[int], upper: Sequence[int], class_counts: np.ndarray
) -> Figure:
    """Fig. 6: label histograms (a) before and (b) after rebalancing, log scale."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    a.bar(np.arange(LEVELS), level_counts, width=1.0, color="tab:blue")
    a.set_yscale("log")
    a.set_xlabel(f"cost level ({INFEASIBLE} = infeasible)")
    a.set_ylabel("cells")
    a.set_title(f"(a) raw: {LEVELS} levels")
    a.annotate(
        f"infeasible: {int(level_counts[INFEASIBLE]):,}",
        (INFEASIBLE, level_counts[INFEASIBLE]),
        xytext=(-10, -14),
        textcoords="offset points",
        ha="right",
        fontsize=8,
    )
    widths = np.asarray(upper) - np.asarray(lower) + 1
    b.bar(
        np.asarray(lower),
        class_counts,
        width=widths,
        align="edge",
        color="tab:orange",
        edgecolor="k",
        linewidth=0.4,
    )
    b.set_yscale("log")
    b.set_xlabel("cost level (bars: classes)")
    b.set_title(f"(b) rebalanced: {len(class_counts)} classes")
    b.annotate(
        f"infeasible: {int(class_counts[-1]):,}",
        (INFEASIBLE, class_counts[-1]),
        xytext=(-10, -14),
        textcoords="offset points",
        ha="right",
        fontsize=8,
    )
    return fig
