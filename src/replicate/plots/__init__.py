"""Figures of the notebooks, one module per part of the paper; here what they all share.

- :mod:`replicate.plots.foot`: the foot soles (Fig. 3), the design space, the cost maps (Fig. 4),
  the workspace and the kinematic maps (eqs. 3, 4; notebook 01);
- :mod:`replicate.plots.dataset`: the world map, sample labels, label histograms (Fig. 6);
- :mod:`replicate.plots.network`: training curves (Fig. 7), the RMSE heatmap (Fig. 8), regret and
  the planners' choices (Fig. 9);
- :mod:`replicate.plots.platform`: the platform runs (Figs. 10-15).

This module holds the shared pieces: :func:`save_figure` (atomic PNG), :func:`top_down` and one
colour per foot (:data:`FOOT_COLOURS`) and per planner (:data:`PLANNER_COLOURS`, the same in every
figure), the planners' legend names and the colormap of label levels.

Maps are drawn top-down as the robot sees them: x (axis 0, forward) points up, y (axis 1, left)
points left; their geometry comes from :mod:`replicate.maps`. Plotting holds no algorithm: every
value drawn comes from the kernels.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure

from replicate.maps import map_extent
from replicate.storage import atomic_write

#: One colour per preset foot.
FOOT_COLOURS = {"ball": "tab:red", "flat": "tab:blue", "soft": "tab:green"}

#: One colour per planner, in every figure (Figs. 9, 11-15).
PLANNER_COLOURS = {"cnn": "tab:red", "oracle": "tab:orange", "baseline": "tab:blue"}

#: The planners' names in legends.
PLANNER_LABELS = {"cnn": "ours (CNN)", "oracle": "exact oracle", "baseline": "baseline [19]"}

#: Label levels 0..254; infeasible cells (drawn as NaN) grey.
LEVEL_CMAP = plt.get_cmap("viridis").with_extremes(bad="0.75")


def save_figure(fig: Figure, path: str | Path, dpi: int = 150) -> Path:
    """Save ``fig`` as PNG at ``path`` atomically (same figure, same bytes)."""
    return atomic_write(
        path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight")
    )


def top_down(ax: plt.Axes, image: np.ndarray, resolution: float, **kwargs: Any) -> ScalarMappable:
    """Draw a hip-centred map ``(sx, sy)`` on ``ax`` top-down (x up, y left), axes in metres."""
    x_min, x_max, y_min, y_max = map_extent(image.shape, resolution)
    im = ax.imshow(image, origin="lower", extent=[y_min, y_max, x_min, x_max], **kwargs)
    ax.invert_xaxis()  # y points left
    ax.set_xlabel("y [m] (left)")
    ax.set_ylabel("x [m] (forward)")
    return im
