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
