"""The simulated world: a terrain heightfield (the paper's platform, flat ground or any array).

A :class:`Heightfield` is a grid of heights, axis 0 along world x, cell ``[i, j]`` centred at
``origin + (i, j) * resolution``. PyBullet facts (measured here, tested): a heightfield shape is
centred on its body's position in x and y, and vertically at ``(h_min + h_max) / 2``; its rows
run along x when the data is passed as ``heights.T.ravel()`` with ``numHeightfieldRows = sx``;
``GEOM_CONCAVE_INTERNAL_EDGE`` stops contacts snagging on the internal triangle edges.

The platform (paper Sec. VI, a custom terrain of convex bumps and holes; ours is procedural and
seeded): about 3 m along x and 1.5 m wide on flat ground, convex bumps 2-8 cm high with radii
5-20 cm, hollows and round holes 2-7 cm deep, and a few low steps (2-4 cm), at 1 cm cells
(finer than the planner's 2 cm map, as on a real robot).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

#: The platform's size [m] and where it starts ahead of the robot's start [m].
PLATFORM_LENGTH, PLATFORM_WIDTH = 3.0, 1.5
PLATFORM_START = 0.55
#: Flat ground around the platform [m] (behind the start, beside and after it).
MARGIN_BEHIND, MARGIN_SIDE, MARGIN_AHEAD = 0.8, 0.6, 1.0
#: The base's start from a user array's low-x edge: hind feet (0.36 m behind) about 0.3 m in [m].
USER_START = 0.7


@dataclass(frozen=True)
class Heightfield:
    """Terrain heights ``(sx, sy)`` [m] on a regular grid, axis 0 along world x."""

    heights: np.ndarray
    resolution: float  # [m]
    origin: tuple[float, float]  # world (x, y) of cell [0, 0]'s centre [m]

    def __post_init__(self) -> None:
        h = np.asarray(self.heights, dtype=np.float64)
        if h.ndim != 2 or min(h.shape) < 2:
            raise ValueError(f"a heightfield must be a 2-D array of at least 2 x 2, got {h.shape}")
        if not np.isfinite(h).all():
            raise ValueError("heightfield heights must be finite (no NaN or inf)")
        if not np.isfinite(self.resolution) or self.resolution <= 0:
            raise ValueError(f"resolution must be a positive length, got {self.resolution!r}")
        object.__setattr__(self, "heights", h)

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape

    @property
    def extent(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``((x_min, x_max), (y_min, y_max))`` of the cell centres [m]."""
        (sx, sy), r, (x0, y0) = self.shape, self.resolution, self.origin
        return (x0, x0 + (sx - 1) * r), (y0, y0 + (sy - 1) * r)

    def height_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear height at world ``(x, y)`` (edges repeated) [m], as PyBullet's triangles."""
        fx = np.clip((np.asarray(x) - self.origin[0]) / self.resolution, 0, self.shape[0] - 1)
        fy = np.clip((np.asarray(y) - self.origin[1]) / self.resolution, 0, self.shape[1] - 1)
        i0 = np.minimum(np.floor(fx).astype(int), self.shape[0] - 2)
        j0 = np.minimum(np.floor(fy).astype(int), self.shape[1] - 2)
        u, v = fx - i0, fy - j0
        h = self.heights
        return (
            h[i0, j0] * (1 - u) * (1 - v)
            + h[i0 + 1, j0] * u * (1 - v)
            + h[i0, j0 + 1] * (1 - u) * v
            + h[i0 + 1, j0 + 1] * u * v
        )


def flat_ground(length: float = 6.0, width: float = 3.0, resolution: float = 0.02) -> Heightfield:
    """Flat ground from x = -1 m, centred in y (a heightfield, so every world is one body)."""
    sx, sy = round(length / resolution) + 1, round(width / resolution) + 1
    return Heightfield(np.zeros((sx, sy)), resolution, (-1.0, -(sy - 1) * resolution / 2))


def _bump(x, y, cx, cy, radius, height):
    """A smooth convex cap (cosine profile) of ``height`` (negative: a hollow)."""
    r = np.hypot(x - cx, y - cy) / radius
    return np.where(r < 1.0, height * 0.5 * (1.0 + np.cos(np.pi * np.minimum(r, 1.0))), 0.0)


def platform(seed: int = 0, resolution: float = 0.01) -> Heightfield:
    """The seeded terrain platform on flat ground; the robot starts at world (0, 0), heading +x.

    The platform spans x in [PLATFORM_START, PLATFORM_START + 3 m], y in [-0.75, 0.75] m.
    """
    rng = np.random.default_rng(seed)
    x0, y0 = -MARGIN_BEHIND, -(PLATFORM_WIDTH / 2 + MARGIN_SIDE)
    length = MARGIN_BEHIND + PLATFORM_START + PLATFORM_LENGTH + MARGIN_AHEAD
    width = PLATFORM_WIDTH + 2 * MARGIN_SIDE
    sx, sy = round(length / resolution) + 1, round(width / resolution) + 1
    x = x0 + np.arange(sx)[:, None] * resolution
    y = y0 + np.arange(sy)[None, :] * resolution
    h = np.zeros((sx, sy))
    xa, xb = PLATFORM_START, PLATFORM_START + PLATFORM_LENGTH
    ya, yb = -PLATFORM_WIDTH / 2, PLATFORM_WIDTH / 2
    on = (x >= xa) & (x <= xb) & (y >= ya) & (y <= yb)
    # A few low steps: the platform's base level changes along x (2-4 cm up or down).
    edges = np.sort(rng.uniform(xa + 0.4, xb - 0.4, size=3))
    level = np.zeros_like(x)
    for edge in edges:
        level = level + np.where(x >= edge, rng.choice([-1.0, 1.0]) * rng.uniform(0.02, 0.04), 0)
    level = np.clip(level - min(0.0, float(level.min())), 0.0, 0.06)  # never below the ground
    n_features = round(PLATFORM_LENGTH * PLATFORM_WIDTH * 12)  # about 12 per square metre
    kinds = rng.choice(["bump", "hollow", "hole"], size=n_features, p=[0.5, 0.3, 0.2])
    bumps, hollows = np.zeros_like(h), np.zeros_like(h)
    for kind in kinds:
        cx, cy = rng.uniform(xa + 0.1, xb - 0.1), rng.uniform(ya + 0.1, yb - 0.1)
        if kind == "bump":  # overlapping bumps merge (their maximum), so heights stay <= 8 cm
            cap = _bump(x, y, cx, cy, rng.uniform(0.05, 0.2), rng.uniform(0.02, 0.08))
            bumps = np.maximum(bumps, cap)
        elif kind == "hollow":
            cap = _bump(x, y, cx, cy, rng.uniform(0.06, 0.2), -rng.uniform(0.02, 0.07))
            hollows = np.minimum(hollows, cap)
        else:  # a round hole with vertical walls
            radius, depth = rng.uniform(0.03, 0.06), rng.uniform(0.02, 0.07)
            hole = np.hypot(x - cx, y - cy) < radius
            hollows = np.where(hole, np.minimum(hollows, -depth), hollows)
    h = np.where(on, 0.02 + level + bumps + hollows, 0.0)  # the platform is a 2 cm board
    return Heightfield(np.maximum(h, -0.05), resolution, (x0, y0))


def as_heightfield(terrain, resolution: float | None = None, seed: int = 0) -> Heightfield:
    """A :class:`Heightfield` from ``"platform"``, ``"flat"``, a Heightfield or a user array.

    A user array (axis 0 = x, heights in metres) needs its ``resolution``; it is placed so that
    the robot starts 0.3 m from its low-x edge (its hind feet; the base, world (0, 0), 0.7 m),
    centred in y, heading +x.
    """
    if isinstance(terrain, Heightfield):
        return terrain
    if isinstance(terrain, str):
        if terrain == "platform":
            return platform(seed, resolution or 0.01)
        if terrain == "flat":
            return flat_ground(resolution=resolution or 0.02)
        raise ValueError(f"unknown terrain {terrain!r}: 'platform', 'flat' or a height array")
    heights = np.asarray(terrain, dtype=np.float64)
    if resolution is None:
        raise ValueError("a user heightfield array needs its resolution (metres per cell)")
    if heights.ndim != 2:
        raise ValueError(f"a heightfield array must be 2-D (axis 0 = x), got shape {heights.shape}")
    if np.isnan(heights).any():
        raise ValueError("the heightfield array has NaN heights: fill them before simulating")
    if heights.shape[0] * resolution < 1.0 or heights.shape[1] * resolution < 0.8:
        raise ValueError(
            f"a {heights.shape[0] * resolution:.2f} x {heights.shape[1] * resolution:.2f} m "
            "heightfield is too small for the robot (at least 1.0 m along x and 0.8 m wide)"
        )
    origin = (-USER_START, -(heights.shape[1] - 1) * resolution / 2)
    return Heightfield(heights, float(resolution), origin)


def load_terrain(client: int, field: Heightfield) -> int:
    """Create ``field`` as a static PyBullet body; returns its body id."""
    sx, sy = field.shape
    h = field.heights
    shape = pb.createCollisionShape(
        pb.GEOM_HEIGHTFIELD,
        meshScale=[field.resolution, field.resolution, 1.0],
        heightfieldData=h.T.ravel().tolist(),
        numHeightfieldRows=sx,
        numHeightfieldColumns=sy,
        flags=pb.GEOM_CONCAVE_INTERNAL_EDGE,
        physicsClientId=client,
    )
    (xa, xb), (ya, yb) = field.extent
    centre = [(xa + xb) / 2, (ya + yb) / 2, (h.min() + h.max()) / 2]
    body = pb.createMultiBody(0, shape, basePosition=centre, physicsClientId=client)
    pb.changeDynamics(body, -1, lateralFriction=0.8, physicsClientId=client)
    return body
