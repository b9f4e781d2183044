"""Map geometry: cell coordinates of hip-centred elevation maps (design.md conventions).

A map is ``(sx, sy)`` cells of ``resolution`` metres, axis 0 along x (forward), axis 1 along y
(left), centred on the moving leg's hip projected on the ground: cell ``(i, j)`` has its centre at
``x = (i - (sx - 1) / 2) * resolution``, ``y = (j - (sy - 1) / 2) * resolution``. Written once here.
"""

from __future__ import annotations

import numpy as np

from replicate.foot import _check_resolution


def grid(shape: tuple[int, int], resolution: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Cell-centre coordinates ``(x, y)``, each ``(sx, sy)`` [m], origin at the map's centre."""
    resolution = _check_resolution(resolution)
    sx, sy = shape
    x = (np.arange(sx) - (sx - 1) / 2.0) * resolution
    y = (np.arange(sy) - (sy - 1) / 2.0) * resolution
    return np.meshgrid(x, y, indexing="ij")


def check_elevation(elevation: np.ndarray) -> np.ndarray:
    """A map as float64, or ``ValueError`` naming the problem: not 2-D, empty, not real, +-inf.

    NaN cells are allowed: they are missing data.
    """
    elevation = np.asarray(elevation)
    if elevation.ndim != 2:
        raise ValueError(f"elevation must be a 2-D map (sx, sy), got shape {elevation.shape}")
    if elevation.size == 0:
        raise ValueError(f"elevation map is empty, shape {elevation.shape}")
    if not np.issubdtype(elevation.dtype, np.number) or np.iscomplexobj(elevation):
        raise ValueError(f"elevation must hold real heights, got dtype {elevation.dtype}")
    if np.isinf(elevation).any():
        raise ValueError("elevation holds +-inf heights; mark missing cells with NaN instead")
    return elevation.astype(np.float64, copy=False)
