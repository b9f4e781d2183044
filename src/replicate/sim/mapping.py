"""The robot's elevation map: vertical ray casts into the simulated world, fused over time.

A scan casts one vertical ray per cell centre of a 2 cm grid around the robot (``rayTestBatch``,
at most 16,383 rays per call). A ray whose first hit is the terrain gives the cell's height plus
Gaussian noise; a ray whose first hit is the robot leaves the cell NaN (occlusion, as on the real
robot); a fraction ``dropout`` of cells is NaN at random (missing returns). Vertical rays stand
in for the robot's depth cameras, without their viewpoint effects (docs/deviations.md).

:class:`ElevationMap` fuses the scans as an elevation mapping pipeline does: a cell takes its
latest valid measurement, so a cell hidden under a leg now keeps what was seen before, and a cell
never seen stays NaN. The planner gets the swing leg's hip-centred 40 x 40 patch of it: the map
cells nearest the patch's cell centres (the map grid is world-fixed, so within 1 cm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb
from scipy.ndimage import maximum_filter

from replicate.maps import cell_position, position_cells

__all__ = [
    "MAX_RAYS",
    "ElevationMap",
    "ElevationMapper",
    "Patch",
    "terrain_max_along",
]

#: PyBullet's limit on rays per ``rayTestBatch`` call.
MAX_RAYS = 16_383


@dataclass(frozen=True)
class Patch:
    """A scanned hip-centred patch: heights in the world frame, axis 0 along world x."""

    heights: np.ndarray  # (n, n) [m], NaN = occluded or dropped
    centre: tuple[float, float]  # world (x, y) of the patch centre (the hip) [m]
    resolution: float  # [m]

    def cell_xy(self, index: tuple[int, int]) -> tuple[float, float]:
        """World ``(x, y)`` of a cell's centre."""
        x, y = cell_position(index, self.heights.shape, self.resolution)
        return self.centre[0] + x, self.centre[1] + y


class ElevationMapper:
    """Ray-cast elevation patches of the world around the robot.

    Parameters
    ----------
    client, terrain, robot : int
        PyBullet client and body ids.
    z_range : (float, float)
        Heights between which rays are cast [m] (above the robot, below the terrain).
    noise_std : float
        Standard deviation of the Gaussian height noise [m].
    dropout : float
        Probability that a cell has no return (NaN).
    rng : numpy Generator
        Source of the noise (seeded by the walk).
    """

    def __init__(
        self,
        client: int,
        terrain: int,
        robot: int,
        z_range: tuple[float, float],
        noise_std: float = 0.0,
        dropout: float = 0.0,
        rng: np.random.Generator | None = None,
        cells: int = 40,
        resolution: float = 0.02,
    ) -> None:
        if noise_std < 0 or not 0 <= dropout < 1:
            raise ValueError(
                f"noise_std must be >= 0 and dropout in [0, 1), got {noise_std}, {dropout}"
            )
        self.client, self.terrain, self.robot = client, terrain, robot
        self.z_range = z_range
        self.noise_std, self.dropout = noise_std, dropout
        self.rng = rng or np.random.default_rng(0)
        self.cells, self.resolution = cells, resolution

    def heights_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """First-hit terrain heights at world points (any shape) [m]; NaN where the robot or
        nothing is hit first. No noise: the ground truth the map is built from."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        flat_x, flat_y = x.ravel(), y.ravel()
        top, bottom = self.z_range[1], self.z_range[0]
        out = np.full(flat_x.size, np.nan)
        for start in range(0, flat_x.size, MAX_RAYS):
            sl = slice(start, start + MAX_RAYS)
            n = flat_x[sl].size
            starts = np.stack([flat_x[sl], flat_y[sl], np.full(n, top)], axis=1)
            ends = np.stack([flat_x[sl], flat_y[sl], np.full(n, bottom)], axis=1)
            hits = pb.rayTestBatch(starts.tolist(), ends.tolist(), physicsClientId=self.client)
            body = np.array([h[0] for h in hits])
            z = np.array([h[3][2] for h in hits])
            out[sl] = np.where(body == self.terrain, z, np.nan)
        return out.reshape(x.shape)


class ElevationMap:
    """A world-fixed 2 cm elevation grid fused from :class:`ElevationMapper` scans.

    Parameters
    ----------
    mapper : ElevationMapper
        Casts the rays (and adds the noise).
    extent : ((x_min, x_max), (y_min, y_max))
        The world area the map covers [m].
    """

    def __init__(self, mapper: ElevationMapper, extent) -> None:
        (xa, xb), (ya, yb) = extent
        r = mapper.resolution
        self.mapper, self.resolution = mapper, r
        self.origin = (xa, ya)
        self.heights = np.full((int((xb - xa) / r) + 1, int((yb - ya) / r) + 1), np.nan)

    def _index(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        i = np.rint((np.asarray(x) - self.origin[0]) / self.resolution).astype(int)
        j = np.rint((np.asarray(y) - self.origin[1]) / self.resolution).astype(int)
        return i, j

    def update(self, centre: tuple[float, float], half_size: tuple[float, float]) -> np.ndarray:
        """Scan the window ``centre +- half_size`` and fuse it; returns the scan (NaN where
        occluded or dropped)."""
        sx, sy = self.heights.shape
        i0, j0 = self._index(centre[0] - half_size[0], centre[1] - half_size[1])
        i1, j1 = self._index(centre[0] + half_size[0], centre[1] + half_size[1])
        i0, j0, i1, j1 = max(0, i0), max(0, j0), min(sx - 1, i1), min(sy - 1, j1)
        if i1 < i0 or j1 < j0:
            return np.empty((0, 0))
        ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
        x = self.origin[0] + ii * self.resolution
        y = self.origin[1] + jj * self.resolution
        scan = self.mapper.heights_at(x, y)
        if self.mapper.noise_std > 0:
            scan = scan + self.mapper.rng.normal(0.0, self.mapper.noise_std, scan.shape)
        if self.mapper.dropout > 0:
            scan = np.where(self.mapper.rng.random(scan.shape) < self.mapper.dropout, np.nan, scan)
        window = self.heights[i0 : i1 + 1, j0 : j1 + 1]
        self.heights[i0 : i1 + 1, j0 : j1 + 1] = np.where(np.isnan(scan), window, scan)
        return scan

    def heights_near(self, xy: np.ndarray) -> np.ndarray:
        """The fused heights of the map cells nearest world points ``xy (n, 2)`` [m] (NaN where
        unknown or off the map)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        i, j = self._index(xy[:, 0], xy[:, 1])
        sx, sy = self.heights.shape
        inside = (i >= 0) & (i < sx) & (j >= 0) & (j < sy)
        out = np.full(len(xy), np.nan)
        out[inside] = self.heights[i[inside], j[inside]]
        return out

    def patch(self, centre: tuple[float, float], cells: int = 40) -> Patch:
        """The hip-centred ``cells x cells`` patch: the map cells nearest its cell centres."""
        ids = np.arange(cells)
        offsets, _ = cell_position((ids, ids), (cells, cells), self.resolution)
        i, j = self._index(centre[0] + offsets, centre[1] + offsets)
        sx, sy = self.heights.shape
        inside_i, inside_j = (i >= 0) & (i < sx), (j >= 0) & (j < sy)
        out = np.full((cells, cells), np.nan)
        values = self.heights[np.clip(i, 0, sx - 1)[:, None], np.clip(j, 0, sy - 1)[None, :]]
        mask = inside_i[:, None] & inside_j[None, :]
        out[mask] = values[mask]
        return Patch(out, (float(centre[0]), float(centre[1])), self.resolution)


def terrain_max_along(patch: Patch, start: np.ndarray, end: np.ndarray) -> float:
    """Highest mapped terrain within 5 cm of the straight swing path (NaN cells ignored)."""
    s = np.linspace(0.0, 1.0, 25)[:, None]
    xy = start[:2] + (end[:2] - start[:2]) * s - np.asarray(patch.centre)
    i, j = position_cells(xy[:, 0], xy[:, 1], patch.heights.shape, patch.resolution)
    r = math.ceil(0.05 / patch.resolution)
    heights = np.where(np.isnan(patch.heights), -np.inf, patch.heights)
    highest = maximum_filter(heights, size=2 * r + 1, mode="nearest")[i, j]
    finite = highest[np.isfinite(highest)]
    return float(finite.max()) if finite.size else max(float(start[2]), float(end[2]))
