"""The foot model's figures (notebook 01): the soles (Fig. 3), the (C_p, C_r) design space, the
cost maps and chosen footholds (Fig. 4), the workspace margin (eq. 4) and the kinematic maps J_K
(eq. 3) with the reasons of infeasibility.

Maps are drawn top-down (:func:`replicate.plots.top_down`); cells are placed by
:mod:`replicate.maps`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from replicate.foot import FootShape
from replicate.maps import cell_position
from replicate.plots import FOOT_COLOURS, top_down

__all__ = [
    "INFEASIBLE_COLOURS",
    "plot_cost_maps",
    "plot_design_space",
    "plot_kinematic_maps",
    "plot_soles",
    "plot_workspace_slices",
]

#: Colours of the reasons a foothold is kinematically infeasible.
INFEASIBLE_COLOURS = {
    "outside_workspace": "0.55",
    "leg_collision": "tab:red",
    "self_collision": "tab:purple",
    "missing": "k",
}


def _footprint_patch(
    index: tuple[int, int], shape: tuple[int, int], foot: FootShape, resolution: float, colour: str
) -> Rectangle:
    """The footprint's cells around candidate ``index`` as a rectangle in plot coordinates."""
    (bx, ax_), (by, ay) = foot.footprint_window(resolution)
    x, y = cell_position(index, shape, resolution)
    h = resolution / 2
    x0, x1 = x - bx * resolution - h, x + ax_ * resolution + h
    y0, y1 = y - by * resolution - h, y + ay * resolution + h
    return Rectangle((y0, x0), y1 - y0, x1 - x0, fill=False, edgecolor=colour, linewidth=1.5)


def plot_soles(feet: Mapping[str, FootShape], resolution: float = 0.02) -> Figure:
    """Fig. 3: each sole ``h_p(x, y)`` over its ``L x W`` footprint, to scale in x and y.

    Top row: the sole as a surface (height exaggerated, axes in metres); bottom row: contours of
    the sole over the footprint, with the map cells the footprint covers.
    """
    fig = plt.figure(figsize=(4.2 * len(feet), 6.5))
    for k, (name, foot) in enumerate(feet.items()):
        x = np.linspace(-foot.length / 2, foot.length / 2, 41)
        y = np.linspace(-foot.width / 2, foot.width / 2, 15)
        gx, gy = np.meshgrid(x, y, indexing="ij")
        h = foot.sole_height(gx, gy)
        ax3 = fig.add_subplot(2, len(feet), k + 1, projection="3d")
        ax3.plot_surface(gx, gy, h, cmap="viridis", linewidth=0, antialiased=True)
        ax3.set_box_aspect((foot.length, foot.width, 0.04))
        ax3.set_zlim(-0.016, 0.016)
        ax3.set_title(f"{name}: $C_p$ = {foot.cp:+.1f}, $C_r$ = {foot.cr:+.1f}")
        ax3.set_xticks([-0.08, 0.0, 0.08])
        ax3.set_yticks([-0.028, 0.028])
        ax3.set_zticks([-0.01, 0.0, 0.01])
        ax3.set_xlabel("x [m]", labelpad=8)
        ax3.set_ylabel("y [m]", labelpad=6)
        ax3.set_zlabel("$h_p$ [m]", labelpad=8)
        ax3.view_init(elev=25, azim=-60)
        ax2 = fig.add_subplot(2, len(feet), len(feet) + k + 1)
        levels = np.linspace(-0.016, 0.016, 17)
        cs = ax2.contourf(gy, gx, h, levels=levels, cmap="viridis", extend="both")
        cx, cy = foot.footprint_offsets(resolution)
        ax2.scatter(*np.meshgrid(cy, cx), s=8, c="k", label="map cells under the foot")
        ax2.set_aspect("equal")
        ax2.set_xticks([-0.02, 0.02])
        ax2.invert_xaxis()
        ax2.set_xlabel("y [m]")
        ax2.set_ylabel("x [m]")
        if k == len(feet) - 1:
            fig.colorbar(cs, ax=ax2, label="$h_p$ [m]")
        ax2.set_title("dots: map cells under the foot", fontsize=8)
    fig.suptitle(
        f"Fig. 3: foot soles $h_p = C_p x^2 + C_r y^2$ over "
        f"L x W = {next(iter(feet.values())).length} x {next(iter(feet.values())).width} m"
    )
    fig.tight_layout()
    return fig


def plot_design_space(
    training: Sequence[FootShape], unseen: Sequence[FootShape], presets: Mapping[str, FootShape]
) -> Figure:
    """The (C_p, C_r) design space: 13 training feet, 12 unseen feet, the three presets."""
    fig, ax = plt.subplots(figsize=(4.5, 4.2))
    ax.scatter([f.cp for f in training], [f.cr for f in training], s=60, c="k", label="training")
    ax.scatter(
        [f.cp for f in unseen],
        [f.cr for f in unseen],
        s=60,
        facecolors="none",
        edgecolors="k",
        label="unseen (test only)",
    )
    for name, foot in presets.items():
        ax.scatter(
            foot.cp,
            foot.cr,
            s=200,
            facecolors="none",
            edgecolors=FOOT_COLOURS.get(name, "tab:gray"),
            linewidths=2,
        )
        ax.annotate(name, (foot.cp, foot.cr), textcoords="offset points", xytext=(8, 8))
    ax.set_xlabel("$C_p$ [1/m] (pitch curvature)")
    ax.set_ylabel("$C_r$ [1/m] (roll curvature)")
    ax.set_aspect("equal")
    ax.set_xlim(-3, 3)
    ax.set_ylim(-3, 3)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title("Foot design space")
    fig.tight_layout()
    return fig


def plot_cost_maps(
    elevation: np.ndarray,
    feet: Mapping[str, FootShape],
    costs: Mapping[str, np.ndarray],
    choices: Mapping[str, tuple[int, int]],
    nominal: tuple[int, int],
    resolution: float = 0.02,
) -> Figure:
    """Fig. 4: (a) the patch with every foot's chosen foothold; (b...) each foot's cost map.

    Cost maps are drawn on a shared colour scale clipped at the 95th percentile; infeasible
    cells are grey. Each chosen footprint is outlined.
    """
    n = len(costs)
    fig, axes = plt.subplots(1, n + 1, figsize=(4.2 * (n + 1), 4.4), layout="constrained")
    im = top_down(axes[0], elevation, resolution, cmap="terrain")
    fig.colorbar(im, ax=axes[0], location="bottom", shrink=0.8, label="height rel. hip [m]")
    axes[0].set_title("(a) elevation patch")
    finite = np.concatenate([c[np.isfinite(c)] for c in costs.values()])
    vmax = float(np.percentile(finite, 95)) if finite.size else 1.0
    cmap = plt.get_cmap("magma_r").with_extremes(bad="0.7")
    nx, ny = cell_position(nominal, elevation.shape, resolution)
    for k, (name, cost) in enumerate(costs.items(), start=1):
        ax = axes[k]
        shown = np.where(np.isfinite(cost), cost, np.nan)
        im = top_down(ax, shown, resolution, cmap=cmap, vmin=0.0, vmax=vmax)
        colour = FOOT_COLOURS.get(name, "tab:cyan")
        for target in (ax, axes[0]):
            target.add_patch(
                _footprint_patch(choices[name], elevation.shape, feet[name], resolution, colour)
            )
            x, y = cell_position(choices[name], elevation.shape, resolution)
            target.plot(
                y, x, "o", color=colour, markersize=5, label=name if target is axes[0] else None
            )
        ax.plot(ny, nx, "+", color="k", markersize=10)
        foot = feet[name]
        ax.set_title(f"({chr(ord('a') + k)}) {name} ($C_p$={foot.cp:+.1f}, $C_r$={foot.cr:+.1f})")
    axes[0].plot(ny, nx, "+", color="k", markersize=10, label="nominal")
    axes[0].legend(loc="lower right", fontsize=7)
    fig.colorbar(im, ax=list(axes[1:]), location="bottom", shrink=0.5, label="smoothed $J_e$")
    return fig


def plot_workspace_slices(
    slices: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    labels: Mapping[str, tuple[str, str]],
    marks: Mapping[str, tuple[float, float]] | None = None,
) -> Figure:
    """Workspace margin K_M (eq. 4) on planes of the hip frame; the border (K_M = 0) in black.

    ``slices`` maps a title to ``(u, v, margin)`` from
    :func:`replicate.kinematics.workspace.margin_slice`; ``labels`` gives its axis names;
    ``marks`` an optional point per title (the standing foot).
    """
    fig, axes = plt.subplots(1, len(slices), figsize=(5.2 * len(slices), 4.6), layout="constrained")
    axes = np.atleast_1d(axes)
    limit = max(float(np.nanmax(np.abs(m))) for _, _, m in slices.values())
    limit = min(limit, 0.2)
    for ax, (title, (u, v, margin)) in zip(axes, slices.items(), strict=True):
        im = ax.pcolormesh(u, v, margin, cmap="RdBu", vmin=-limit, vmax=limit, shading="auto")
        ax.contour(u, v, margin, levels=[0.0], colors="k", linewidths=1.2)
        if marks and title in marks:
            ax.plot(*marks[title], "*", color="gold", markersize=12, markeredgecolor="k")
        ax.set_aspect("equal")
        ax.set_xlabel(labels[title][0])
        ax.set_ylabel(labels[title][1])
        ax.set_title(title)
    fig.colorbar(im, ax=list(axes), label="workspace margin $K_M$ [m]")
    return fig


def plot_kinematic_maps(
    maps: Mapping[str, tuple[np.ndarray, np.ndarray, Mapping[str, np.ndarray]]],
    resolution: float = 0.02,
) -> Figure:
    """J_K (eq. 3) maps with every infeasible cell coloured by its reason.

    ``maps`` maps a title to ``(elevation, J_K, reasons)``, where ``reasons`` maps the names of
    :data:`INFEASIBLE_COLOURS` to boolean masks. Top row: the elevation; bottom row: J_K.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    n = len(maps)
    fig, axes = plt.subplots(2, n, figsize=(4.6 * n, 8.4), layout="constrained", squeeze=False)
    for k, (title, (elevation, cost, reasons)) in enumerate(maps.items()):
        im = top_down(axes[0, k], elevation, resolution, cmap="terrain")
        fig.colorbar(im, ax=axes[0, k], shrink=0.8, label="height rel. hip [m]")
        axes[0, k].set_title(title)
        finite = np.where(np.isfinite(cost), cost, np.nan)
        im = top_down(axes[1, k], finite, resolution, cmap="viridis", vmin=0.0, vmax=1.0)
        for reason, colour in INFEASIBLE_COLOURS.items():
            mask = reasons.get(reason)
            if mask is not None and mask.any():
                overlay = np.where(mask, 1.0, np.nan)
                top_down(axes[1, k], overlay, resolution, cmap=ListedColormap([colour]))
        axes[1, k].set_title(f"$J_K$, feasible {np.isfinite(cost).mean():.0%}")
        fig.colorbar(im, ax=axes[1, k], shrink=0.8, label="$J_K$")
    handles = [Patch(color=c, label=r.replace("_", " ")) for r, c in INFEASIBLE_COLOURS.items()]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles))
    return fig
