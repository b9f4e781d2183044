"""Map geometry: cells, positions and mirroring of hip-centred elevation maps
(``docs/conventions.md``). Every module that turns a cell into a position, a position into a
cell, or one leg's map into another's calls this module; nothing re-derives it.

A map is ``(sx, sy)`` cells of ``resolution`` metres, axis 0 along x (forward), axis 1 along y
(left), centred on the moving leg's hip projected on the ground: cell ``(i, j)`` has its centre at
``x = (i - (sx - 1) / 2) * resolution``, ``y = (j - (sy - 1) / 2) * resolution``.

Mirroring (ANYmal C is mirror-symmetric): a leg's map seen as the LF leg's map is the same array
with y flipped for right legs and x flipped for hind legs (:data:`MIRROR`); the networks, the
labels and the oracle are all built for LF, and every leg is planned on its mirrored map.
"""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = [
    "GROUND_BELOW_HIP",
    "MAX_HEIGHT",
    "MIRROR",
    "WORLD_FRAME_HINT",
    "cell_position",
    "check_elevation",
    "check_heights",
    "check_resolution",
    "edge_pad",
    "from_grid_map",
    "grid",
    "infeasible_reason",
    "map_extent",
    "mirror_index",
    "mirror_map",
    "position_cell",
    "position_cells",
]

#: Sign flips that map a leg onto LF: the (x, y) mirror of positions about the hip.
MIRROR = {"LF": (1, 1), "RF": (1, -1), "LH": (-1, 1), "RH": (-1, -1)}


def check_resolution(resolution: float) -> float:
    """The cell size as a positive finite float [m], or ``ValueError`` naming the problem."""
    if not isinstance(resolution, int | float | np.floating | np.integer) or not math.isfinite(
        resolution
    ):
        raise ValueError(f"resolution must be a finite number of metres, got {resolution!r}")
    if resolution <= 0:
        raise ValueError(f"resolution must be positive, got {resolution} m")
    return float(resolution)


def grid(shape: tuple[int, int], resolution: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Cell-centre coordinates ``(x, y)``, each ``(sx, sy)`` [m], origin at the map's centre."""
    resolution = check_resolution(resolution)
    sx, sy = shape
    x = (np.arange(sx) - (sx - 1) / 2.0) * resolution
    y = (np.arange(sy) - (sy - 1) / 2.0) * resolution
    return np.meshgrid(x, y, indexing="ij")


def cell_position(index, shape: tuple[int, int], resolution: float):
    """``(x, y)`` [m] of a cell's centre in the map frame; ``index`` is ``(i, j)`` of ints or of
    arrays (then ``x`` and ``y`` are arrays of the same shape)."""
    i, j = index
    return (i - (shape[0] - 1) / 2) * resolution, (j - (shape[1] - 1) / 2) * resolution


def position_cell(
    xy: tuple[float, float], shape: tuple[int, int], resolution: float
) -> tuple[int, int]:
    """The cell holding map-frame position ``(x, y)`` [m]; ``ValueError`` outside the map."""
    i = round(xy[0] / resolution + (shape[0] - 1) / 2)
    j = round(xy[1] / resolution + (shape[1] - 1) / 2)
    if not (0 <= i < shape[0] and 0 <= j < shape[1]):
        raise ValueError(f"position {xy} lies outside the {shape[0]} x {shape[1]} map")
    return i, j


def position_cells(
    x: np.ndarray,
    y: np.ndarray,
    shape: tuple[int, int],
    resolution: float,
    origin: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`position_cell`: integer cell arrays ``(i, j)`` of positions ``(x, y)``
    in a frame where the map's centre lies at ``origin`` (e.g. base-frame points and a map centred
    on the hip), clipped to the map (positions beyond its border get the border cell)."""
    i = np.rint(np.asarray(x) / resolution + ((shape[0] - 1) / 2 - origin[0] / resolution))
    j = np.rint(np.asarray(y) / resolution + ((shape[1] - 1) / 2 - origin[1] / resolution))
    return (
        np.clip(i, 0, shape[0] - 1).astype(np.intp),
        np.clip(j, 0, shape[1] - 1).astype(np.intp),
    )


def edge_pad(values: np.ndarray, pad: int | tuple[tuple[int, int], tuple[int, int]]) -> np.ndarray:
    """``np.pad(values, pad, mode="edge")`` of a 2-D array by clipped indices: the same values,
    about 10x faster on a 40 x 40 map (the kernels pad on every call). ``pad``: cells on every
    side, or ``((before_0, after_0), (before_1, after_1))``."""
    (a, b), (c, d) = ((pad, pad), (pad, pad)) if isinstance(pad, int | np.integer) else pad
    n0, n1 = values.shape
    i, j = _edge_indices(n0, int(a), int(b)), _edge_indices(n1, int(c), int(d))
    return values[i[:, None], j]


@functools.lru_cache(maxsize=64)
def _edge_indices(n: int, before: int, after: int) -> np.ndarray:
    """The clipped indices of :func:`edge_pad` along one axis (cached, read-only)."""
    index = np.clip(np.arange(-before, n + after), 0, n - 1)
    index.setflags(write=False)
    return index


def map_extent(shape: tuple[int, int], resolution: float) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` [m] of the map's outer cell borders."""
    hx = shape[0] * resolution / 2
    hy = shape[1] * resolution / 2
    return -hx, hx, -hy, hy


def mirror_map(array: np.ndarray, leg: str) -> np.ndarray:
    """A map (or a stack of maps, last two axes) of ``leg`` seen as the LF leg's, and back (the
    mirror is its own inverse). A view, not a copy."""
    mx, my = MIRROR[leg]
    return array[..., ::mx, ::my]


def mirror_index(index: tuple[int, int], shape: tuple[int, int], leg: str) -> tuple[int, int]:
    """The cell of ``index`` in :func:`mirror_map`'s array, and back."""
    mx, my = MIRROR[leg]
    i, j = index
    return (i if mx > 0 else shape[0] - 1 - i, j if my > 0 else shape[1] - 1 - j)


#: [m] the largest height a hip-centred map may hold: ANYmal's legs reach 0.73 m below the hip,
#: so anything beyond 2 m is another unit or another frame (:func:`check_heights`).
MAX_HEIGHT = 2.0
#: [m] where the ground lies below ANYmal C's hip when it stands (the planners' maps are relative
#: to the hip: docs/conventions.md).
GROUND_BELOW_HIP = -0.54


def check_heights(elevation: np.ndarray) -> np.ndarray:
    """:func:`check_elevation`, and ``ValueError`` when a finite height lies beyond
    :data:`MAX_HEIGHT` [m] from the hip: heights in millimetres, or in the world frame of a
    large terrain, are not a hip-centred map in metres."""
    elevation = check_elevation(elevation)
    finite = elevation[np.isfinite(elevation)]
    if finite.size and np.abs(finite).max() > MAX_HEIGHT:
        worst = float(finite[np.argmax(np.abs(finite))])
        raise ValueError(
            f"elevation holds a height of {worst:g}, beyond +-{MAX_HEIGHT:g} m of the hip: "
            f"expected heights in metres relative to the hip; the ground is near "
            f"{GROUND_BELOW_HIP} m "
            "(millimetres? divide by 1000; a world-frame map? subtract the hip's height)"
        )
    return elevation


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


def from_grid_map(
    layer: np.ndarray,
    resolution: float,
    position: tuple[float, float],
    length: tuple[float, float],
    start_index: tuple[int, int],
    hip: tuple[float, float, float],
    yaw: float = 0.0,
    cells: int = 40,
    patch_resolution: float = 0.02,
) -> np.ndarray:
    """The planners' hip-centred patch from a ROS grid_map layer (elevation_mapping's
    ``elevation``, heights in the map frame).

    grid_map's conventions (``grid_map_core/src/GridMapMath.cpp``: ``getPositionFromIndex``,
    ``getIndexFromBufferIndex``; docs/conventions.md, "grid_map maps"): the layer is stored as a
    circular buffer, its storage cell ``b`` holding the map's cell ``u = (b - start_index) mod
    size``; the cell ``u = (0, 0)`` lies at the map's *maximal* corner, and ``u`` grows towards
    -x (axis 0) and -y (axis 1): the centre of cell ``u`` is ``position + length / 2 -
    resolution (u + 1/2)``, ``position`` being the map's centre in the map frame.

    Parameters
    ----------
    layer : ndarray, shape (n0, n1)
        The layer's matrix as stored (``map["elevation"]``), heights [m] in the map frame, NaN
        where unknown.
    resolution : float
        grid_map's cell size [m].
    position : (float, float)
        The map's centre in the map frame [m] (``getPosition()``).
    length : (float, float)
        The map's side lengths [m] (``getLength()``, ``n * resolution``).
    start_index : (int, int)
        The circular buffer's start index (``getStartIndex()``; (0, 0) for a map never moved).
    hip : (float, float, float)
        The leg's hip in the map frame [m]: the patch is centred on its ``(x, y)`` and heights
        are given relative to its ``z``.
    yaw : float
        The robot's heading in the map frame [rad]: the patch's axis 0 points along it.
    cells, patch_resolution : int, float
        The patch's size and cell size (the planners': 40 x 40, 0.02 m).

    Returns
    -------
    ndarray, shape (cells, cells)
        Heights [m] relative to the hip, axis 0 = x forward, NaN where the map does not reach or
        knows nothing. Each patch cell takes the grid_map cell its centre falls in (nearest
        cell, no interpolation).
    """
    layer = np.asarray(layer, dtype=np.float64)
    if layer.ndim != 2 or layer.size == 0:
        raise ValueError(f"the layer must be a 2-D matrix, got shape {layer.shape}")
    resolution = check_resolution(resolution)
    size = np.array(layer.shape)
    length = np.asarray(length, dtype=float)
    if length.shape != (2,) or not np.allclose(length, size * resolution, atol=resolution / 2):
        raise ValueError(
            f"length {tuple(length)} m does not fit a {layer.shape} layer at {resolution} m cells "
            f"({tuple(size * resolution)} m)"
        )
    start = np.asarray(start_index, dtype=int)
    if start.shape != (2,) or (start < 0).any() or (start >= size).any():
        raise ValueError(f"start_index {start_index} lies outside the {layer.shape} buffer")
    x, y = grid((cells, cells), patch_resolution)
    c, s = np.cos(yaw), np.sin(yaw)
    px = hip[0] + c * x - s * y
    py = hip[1] + s * x + c * y
    corner = np.asarray(position, dtype=float) + length / 2  # the maximal corner
    u0 = np.floor((corner[0] - px) / resolution).astype(int)
    u1 = np.floor((corner[1] - py) / resolution).astype(int)
    inside = (u0 >= 0) & (u0 < size[0]) & (u1 >= 0) & (u1 < size[1])
    b0 = (np.clip(u0, 0, size[0] - 1) + start[0]) % size[0]
    b1 = (np.clip(u1, 0, size[1] - 1) + start[1]) % size[1]
    return np.where(inside, layer[b0, b1], np.nan) - float(hip[2])


#: [m] a map whose median height lies above this is not the ground below a standing robot's hip
#: (ANYmal C stands 0.44-0.60 m above it): most likely a world-frame map.
WORLD_FRAME_HINT = -0.25


def infeasible_reason(elevation: np.ndarray, height_range: tuple[float, float] | None) -> str:
    """Why no cell of ``elevation`` can be a foothold, as far as its heights tell: every cell
    missing, most mapped cells outside the network's ``height_range`` (another frame or unit),
    or neither (every cell is out of the leg's reach, or its terrain rules it out)."""
    finite = np.isfinite(elevation)
    if not finite.any():
        return "every cell is missing (NaN): the map holds no heights"
    if height_range is not None:
        lo, hi = height_range
        outside = finite & ((elevation < lo) | (elevation > hi))
        if outside.sum() >= 0.5 * finite.sum():
            return (
                f"{outside.sum()} of {finite.sum()} mapped cells lie outside the network's height "
                f"range [{lo:.3f}, {hi:.3f}] m (heights {np.nanmin(elevation):.3f} to "
                f"{np.nanmax(elevation):.3f} m): expected heights in metres relative to the hip; "
                f"the ground is near {GROUND_BELOW_HIP} m"
            )
    median = float(np.median(elevation[finite]))
    if median > WORLD_FRAME_HINT:
        return (
            f"no cell is within the leg's reach, and the map's median height is {median:+.3f} m: "
            f"expected heights in metres relative to the hip; the ground is near "
            f"{GROUND_BELOW_HIP} m (a world-frame map? subtract the hip's height)"
        )
    return (
        "no cell is feasible for this foot and leg: out of the leg's reach, or ruled out by "
        "the terrain (the cost map is infeasible everywhere)"
    )
