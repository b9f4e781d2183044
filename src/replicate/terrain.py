"""Terrain primitives in metres (paper Sec. IV-B's ingredients: flat regions, steps, concavities,
bumps, rough patches, slopes).

Each primitive is a pure function of the cell-centre coordinates ``(x, y)`` of
:func:`replicate.maps.grid` and of sizes in metres; it returns a height field [m] to be summed
with others. The quadratic primitives have a known curvature (``h = k r^2`` has
``c_{x,2} = c_{y,2} = k``), which is what the foot model compares against:

- :func:`hollow`: a paraboloid bowl, curvature ``+depth / radius^2`` (a ball foot's match);
- :func:`bump`: a paraboloid cap, curvature ``-height / radius^2``;
- :func:`ridge`: a parabolic ridge whose crest runs along y, curvature ``-height / half_width^2``
  along x and 0 along y (the SoftFoot-Q's match, ``(C_p, C_r) = (-2.4, 0)``).

:func:`example_patch` composes them into the 40 x 40 hip-centred patch of notebook 01 (Fig. 4).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter

from replicate.maps import grid

__all__ = [
    "TERRAIN_FAMILIES",
    "TILE_KINDS",
    "WIDE_TILE_KINDS",
    "WORLD_MAX_HEIGHT",
    "WORLD_MIN_HEIGHT",
    "bump",
    "example_patch",
    "hollow",
    "ridge",
    "roughness",
    "slope",
    "world_map",
]


def hollow(
    x: np.ndarray, y: np.ndarray, centre: tuple[float, float], radius: float, depth: float
) -> np.ndarray:
    """A paraboloid hollow ``-depth (1 - r^2 / radius^2)`` inside ``radius``, 0 outside [m]."""
    r2 = ((x - centre[0]) ** 2 + (y - centre[1]) ** 2) / radius**2
    return np.where(r2 < 1.0, -depth * (1.0 - r2), 0.0)


def bump(
    x: np.ndarray, y: np.ndarray, centre: tuple[float, float], radius: float, height: float
) -> np.ndarray:
    """A paraboloid bump ``height (1 - r^2 / radius^2)`` inside ``radius``, 0 outside [m]."""
    return -hollow(x, y, centre, radius, height)


def ridge(
    x: np.ndarray,
    y: np.ndarray,
    x0: float,
    half_width: float,
    height: float,
    y_range: tuple[float, float] = (-np.inf, np.inf),
) -> np.ndarray:
    """A parabolic ridge with its crest along y at ``x = x0``, within ``y_range`` [m]."""
    u2 = ((x - x0) / half_width) ** 2
    inside = (u2 < 1.0) & (y >= y_range[0]) & (y <= y_range[1])
    return np.where(inside, height * (1.0 - u2), 0.0)


def slope(x: np.ndarray, y: np.ndarray, gradient: tuple[float, float]) -> np.ndarray:
    """A plane through the origin with gradient ``(dh/dx, dh/dy)``."""
    return gradient[0] * x + gradient[1] * y


def roughness(
    shape: tuple[int, int], rng: np.random.Generator, amplitude: float, correlation: float = 1.0
) -> np.ndarray:
    """Gaussian-smoothed white noise with standard deviation ``amplitude`` [m].

    ``correlation`` is the smoothing kernel's standard deviation in cells.
    """
    noise = rng.standard_normal(shape)
    if correlation > 0:
        noise = gaussian_filter(noise, correlation, mode="reflect")
    std = noise.std()
    return amplitude * noise / std if std > 0 else noise


def example_patch(
    rng: np.random.Generator,
    size: int = 40,
    resolution: float = 0.02,
    hip_height: float = 0.5,
) -> np.ndarray:
    """The rough example patch of Fig. 4, hip-centred, heights relative to the hip [m].

    One quadrant each holds a hollow (curvature near +2.4 /m), a ridge with its crest along y
    (near -2.4 /m along x), a bump, and flat ground; a slope and a rough strip complete it. Sizes
    and positions are jittered by ``rng``; the layout stays the same, so every preset foot has a
    good place to go.

    Returns
    -------
    ndarray, shape (size, size), float32
    """
    x, y = grid((size, size), resolution)
    half = size * resolution / 2.0
    jitter = rng.uniform(-1.0, 1.0, size=8) * 0.02
    h = np.zeros((size, size))
    h += hollow(x, y, (0.45 * half + jitter[0], -0.45 * half + jitter[1]), 0.16, 0.06)
    h += ridge(x, y, -0.5 * half + jitter[2], 0.14, 0.046, y_range=(0.05, half))
    h += bump(x, y, (0.5 * half + jitter[3], 0.55 * half + jitter[4]), 0.12, 0.04)
    # A gentle slope and a rough strip at the back-right, away from the features.
    back_right = (x < -0.2 * half) & (y < -0.1 * half)
    h += np.where(back_right, slope(x + half, y, (0.0, -0.15 + jitter[5])), 0.0)
    h += np.where(back_right, roughness((size, size), rng, 0.006, 0.8), 0.0)
    h += roughness((size, size), rng, 0.0005, 1.0)  # sensor-like noise everywhere
    return (h - hip_height).astype(np.float32)


#: Bounds of the world map (paper Sec. IV-B): highest obstacle and lowest point [m].
WORLD_MAX_HEIGHT = 0.8
WORLD_MIN_HEIGHT = -0.07
#: Tile kinds of the world map, each a small generator below: the paper's families (Sec. IV-B).
TILE_KINDS = ("flat", "steps", "blocks", "hollows", "holes", "bumps", "rocks", "rough", "slope")
#: The wider families (issue 38): :data:`TILE_KINDS` plus tiles of small mixed features (bowls,
#: finite humps, trapezoid berms, pits and slots side by side, merged) and of low steps (1-5 cm),
#: which the paper's tiles hold only one kind at a time or not at all (docs/deviations.md).
WIDE_TILE_KINDS = (*TILE_KINDS, "mixed", "low_steps")
#: The world maps' terrain families by name (``DatasetConfig.terrain_families``).
TERRAIN_FAMILIES = {"paper": TILE_KINDS, "wide": WIDE_TILE_KINDS}


def _terraces(x, y, rng, treads: tuple[float, float], steps: tuple[float, float], count: int):
    """Terraces along a random axis (x or y): ``count`` treads of ``treads`` [m], each step up
    or down by ``steps`` [m]."""
    u = x if rng.random() < 0.5 else y
    u = u - u.min()
    edges = np.cumsum(rng.uniform(*treads, size=count))
    heights = np.cumsum(rng.uniform(*steps, size=count) * rng.choice([-1, 1], size=count))
    level = np.searchsorted(edges, u)
    return np.concatenate([[0.0], heights])[np.clip(level, 0, count)]


def _tile_steps(x, y, rng):
    """Terraces along a random axis: step heights 0.04-0.25 m, treads 0.3-0.8 m."""
    return _terraces(x, y, rng, (0.3, 0.8), (0.04, 0.25), 8)


def _tile_blocks(x, y, rng):
    """Boxes 0.1-0.8 m high, 0.2-0.8 m wide: obstacles a foot can only stand beside or on."""
    h = np.zeros_like(x)
    for _ in range(rng.integers(2, 6)):
        cx, cy = rng.uniform(x.min(), x.max()), rng.uniform(y.min(), y.max())
        wx, wy = rng.uniform(0.1, 0.4, size=2)
        box = (np.abs(x - cx) < wx) & (np.abs(y - cy) < wy)
        h = np.where(box, np.maximum(h, rng.uniform(0.1, WORLD_MAX_HEIGHT)), h)
    return h


def _scatter(x, y, rng, count, shape_fn):
    h = np.zeros_like(x)
    for _ in range(count):
        centre = (rng.uniform(x.min(), x.max()), rng.uniform(y.min(), y.max()))
        h = h + shape_fn(centre)
    return h


def _tile_hollows(x, y, rng):
    """Paraboloid hollows 0.02-0.07 m deep, radii 0.08-0.3 m (curvatures 0.2-11 /m)."""
    return _scatter(
        x,
        y,
        rng,
        rng.integers(6, 16),
        lambda c: hollow(x, y, c, rng.uniform(0.08, 0.3), rng.uniform(0.02, 0.07)),
    )


def _tile_holes(x, y, rng):
    """Flat-bottomed pits 0.03-0.07 m deep, radii 0.04-0.15 m."""

    def pit(c):
        r = rng.uniform(0.04, 0.15)
        return np.where((x - c[0]) ** 2 + (y - c[1]) ** 2 < r**2, -rng.uniform(0.03, 0.07), 0.0)

    return _scatter(x, y, rng, rng.integers(8, 20), pit)


def _tile_bumps(x, y, rng):
    """Paraboloid bumps and ridges 0.02-0.1 m high, radii 0.08-0.3 m."""
    h = _scatter(
        x,
        y,
        rng,
        rng.integers(6, 14),
        lambda c: bump(x, y, c, rng.uniform(0.08, 0.3), rng.uniform(0.02, 0.1)),
    )
    for _ in range(rng.integers(1, 4)):
        h = h + ridge(
            x, y, rng.uniform(x.min(), x.max()), rng.uniform(0.08, 0.2), rng.uniform(0.02, 0.08)
        )
    return h


def _tile_rocks(x, y, rng):
    """Many small rocks: bumps 0.02-0.15 m high, radii 0.03-0.12 m, some overlapping."""
    return _scatter(
        x,
        y,
        rng,
        rng.integers(30, 70),
        lambda c: bump(x, y, c, rng.uniform(0.03, 0.12), rng.uniform(0.02, 0.15)),
    )


def _segment_offset(x, y, centre, heading, half_length):
    """Distance [m] of every point to a segment of ``2 half_length`` through ``centre``."""
    ux, uy = np.cos(heading), np.sin(heading)
    dx, dy = x - centre[0], y - centre[1]
    along = np.clip(dx * ux + dy * uy, -half_length, half_length)
    return np.hypot(dx - along * ux, dy - along * uy)


def _tile_mixed(x, y, rng):
    """Small features side by side, 25-60 per 2 m tile: paraboloid bowls (radius 0.08-0.3 m,
    curvature 2 D / R^2 of 0.5-6 /m, at most 7 cm deep), humps round a crest segment (0-0.4 m
    long, half-width 0.06-0.2 m, curvature 1-6 /m, at most 6 cm high), trapezoid berms (crest
    0.02-0.15 m wide, 1-8 cm high, flank gradient 0.2-1.0, 0.1-0.4 m long) and pits or slots
    with vertical walls (0.04-0.14 m wide, up to 0.35 m long, 2-7 cm deep); any heading. Raised
    features merge by their maximum, bowls and pits carve by their minimum."""
    raised, carved = np.zeros_like(x), np.zeros_like(x)
    for _ in range(rng.integers(25, 61)):
        centre = (rng.uniform(x.min(), x.max()), rng.uniform(y.min(), y.max()))
        heading = rng.uniform(0.0, np.pi)
        kind = rng.integers(0, 4)
        if kind == 0:  # bowl
            radius = rng.uniform(0.08, 0.3)
            depth = min(rng.uniform(0.5, 6.0) * radius**2 / 2, 0.07)
            carved = np.minimum(carved, hollow(x, y, centre, radius, depth))
        elif kind == 1:  # hump round a crest segment
            half, length = rng.uniform(0.06, 0.2), rng.uniform(0.0, 0.4)
            height = min(rng.uniform(1.0, 6.0) * half**2 / 2, 0.06)
            off = _segment_offset(x, y, centre, heading, length / 2)
            raised = np.maximum(raised, height * np.clip(1.0 - (off / half) ** 2, 0.0, None))
        elif kind == 2:  # trapezoid berm
            crest, height = rng.uniform(0.02, 0.15), rng.uniform(0.01, 0.08)
            gradient, length = rng.uniform(0.2, 1.0), rng.uniform(0.1, 0.4)
            off = _segment_offset(x, y, centre, heading, length / 2)
            berm = np.clip((crest / 2 + height / gradient - off) * gradient, 0.0, height)
            raised = np.maximum(raised, berm)
        else:  # pit or slot
            width = rng.uniform(0.04, 0.14)
            length = max(width, rng.uniform(0.04, 0.35))
            off = _segment_offset(x, y, centre, heading, (length - width) / 2)
            carved = np.minimum(carved, np.where(off < width / 2, -rng.uniform(0.02, 0.07), 0.0))
    return raised + carved


def _tile_low_steps(x, y, rng):
    """Low terraces along a random axis: step heights 0.01-0.05 m up or down, treads
    0.2-0.6 m (the paper's "steps with various heights" below the steps tile's 4 cm)."""
    return _terraces(x, y, rng, (0.2, 0.6), (0.01, 0.05), 12)


def _tile_rough(x, y, rng):
    return roughness(x.shape, rng, rng.uniform(0.005, 0.03), rng.uniform(0.5, 3.0))


def _tile_slope(x, y, rng):
    """A plane of gradient 0.1-0.5 (6-27 deg), rising from the tile's low corner."""
    g = rng.uniform(0.1, 0.5) * np.array([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a)])
    h = slope(x, y, (g[0], g[1]))
    return h - h.min()


_TILES = {
    "flat": lambda x, y, rng: np.zeros_like(x),
    "steps": _tile_steps,
    "blocks": _tile_blocks,
    "hollows": _tile_hollows,
    "holes": _tile_holes,
    "bumps": _tile_bumps,
    "rocks": _tile_rocks,
    "rough": _tile_rough,
    "slope": _tile_slope,
    "mixed": _tile_mixed,
    "low_steps": _tile_low_steps,
}


def world_map(
    rng: np.random.Generator,
    cells: int = 600,
    resolution: float = 0.02,
    tile_cells: int = 100,
    kinds: tuple[str, ...] = TILE_KINDS,
) -> tuple[np.ndarray, np.ndarray]:
    """The procedural world map the training patches are cut from (paper Sec. IV-B).

    Square tiles of ``tile_cells`` (2 m), each of one kind of ``kinds`` (:data:`TILE_KINDS`, or
    :data:`WIDE_TILE_KINDS`; every kind appears), with light sensor-like roughness everywhere;
    heights clipped to the paper's bounds [``WORLD_MIN_HEIGHT``, ``WORLD_MAX_HEIGHT``] around the
    ground level 0.

    Returns
    -------
    heights : ndarray, shape (cells, cells), float32
        Heights above the ground [m], axis 0 = x.
    kinds : ndarray, shape (cells // tile_cells, cells // tile_cells), int
        Index into ``kinds`` of every tile.
    """
    unknown = sorted(set(kinds) - set(_TILES))
    if unknown or not kinds:
        raise ValueError(f"unknown tile kind(s) {unknown}; kinds are {tuple(_TILES)}")
    if cells % tile_cells:
        raise ValueError(f"world cells {cells} must be a multiple of tile_cells {tile_cells}")
    n = cells // tile_cells
    index = rng.permutation(np.resize(np.arange(len(kinds)), n * n)).reshape(n, n)
    heights = np.zeros((cells, cells))
    x, y = grid((tile_cells, tile_cells), resolution)
    for a in range(n):
        for b in range(n):
            tile = _TILES[kinds[index[a, b]]](x, y, rng)
            heights[
                a * tile_cells : (a + 1) * tile_cells, b * tile_cells : (b + 1) * tile_cells
            ] = tile
    heights += roughness(heights.shape, rng, 0.001, 1.0)  # 1 mm: a filtered elevation map
    return np.clip(heights, WORLD_MIN_HEIGHT, WORLD_MAX_HEIGHT).astype(np.float32), index
