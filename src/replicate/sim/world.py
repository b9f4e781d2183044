"""The simulated world: a terrain heightfield (the paper's platform, flat ground or any array).

A :class:`Heightfield` is a grid of heights, axis 0 along world x, cell ``[i, j]`` centred at
``origin + (i, j) * resolution``. PyBullet facts (measured here, tested): a heightfield shape is
centred on its body's position in x and y, and vertically at ``(h_min + h_max) / 2``; its rows
run along x when the data is passed as ``heights.T.ravel()`` with ``numHeightfieldRows = sx``;
``GEOM_CONCAVE_INTERNAL_EDGE`` stops contacts snagging on the internal triangle edges.

The platform (paper Sec. VI, a custom terrain "with convex surfaces and holes"; ours is
procedural and seeded, :func:`platform`, version :data:`PLATFORM_VERSION`): 3 m along x and
1.5 m wide on flat ground, 1 cm cells (finer than the planner's 2 cm map, as on a real robot).
Version 3 (issue 25) is designed from the analytic cost of the three feet (:data:`DESIGN`,
:class:`PlatformDesign`): along the crawl's foot tracks over a 2.5 m measured section, bowls
whose curvature matches the ball's model (radius 12-15 cm), parabolic humps across the path that
fit the soft sole's rocker (3-4 /m along it), ridges and holes the flat foot must avoid; flanks at
most 35 deg (holes' walls vertical), no level step. A step section (a 2-4 cm plateau) follows, to
be reported on its own. :mod:`replicate.sim.density` measures how often a crawl's nominal
footholds meet a feature and whether the feet would choose differently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

__all__ = [
    "DESIGN",
    "FOOT_TRACKS",
    "KINDS",
    "MEASURED_LENGTH",
    "PLATFORM_START",
    "PLATFORM_VERSION",
    "TERRAIN_FRICTION",
    "USER_START",
    "Heightfield",
    "PlatformDesign",
    "as_heightfield",
    "feature_field",
    "flat_ground",
    "load_terrain",
    "measured_section",
    "platform",
]

#: The platform's size [m] and where it starts ahead of the robot's start [m].
PLATFORM_LENGTH, PLATFORM_WIDTH = 3.0, 1.5
PLATFORM_START = 0.55
#: The measured section's length from PLATFORM_START [m]; the step section follows it.
MEASURED_LENGTH = 2.5
#: Bump when :func:`platform`'s terrain changes: stored platform runs are keyed by it.
PLATFORM_VERSION = 3
#: Flat ground around the platform [m] (behind the start, beside and after it).
MARGIN_BEHIND, MARGIN_SIDE, MARGIN_AHEAD = 0.8, 0.6, 1.0
#: The base's start from a user array's low-x edge: hind feet (0.36 m behind) about 0.3 m in [m].
USER_START = 0.7
#: The terrain's lateral friction: Bullet multiplies both bodies' (see :func:`load_terrain`).
TERRAIN_FRICTION = 1.0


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


@dataclass(frozen=True)
class PlatformDesign:
    """The platform's features, designed from the analytic cost of the three feet (issue 25):
    each kind is shaped so that the exact oracle's cost (eq. 9, on the class index) of one foot
    at its centre is lower than on flat ground, or higher for the flat foot, measured on single
    features in notebook 06 (:func:`replicate.sim.density.feature_response`). Along each foot
    track (the crawl's feet at y = +-0.249 m) a station every 25 cm holds one feature, of a kind
    drawn by ``mix``, half of them on the track, half 5-15 cm beside it; every range is drawn
    uniformly.

    - Bowls for the ball (``C_p = C_r = 2.4 /m``): paraboloids ``z = -D (1 - r^2 / R^2)`` whose
      curvature ``2 D / R^2`` is 2.8-3.0 /m (a little above the ball's: the fit over the map's
      cells and the 5 x 5 average flatten it), radius 12-15 cm (the ball's model is a paraboloid
      over a 16 x 5.6 cm footprint, not a 3 cm sphere): 2.0-3.4 cm deep;
    - humps for the soft sole (``C_p = -2.4 /m``, ``C_r = 0``): parabolic ridges across the path,
      ``z = H (1 - d^2 / R^2)`` over the distance ``d`` to a crest line 15-30 cm long, curvature
      ``2 H / R^2`` of 3-4 /m along the sole and none across it, half-width 10-15 cm: 1.5-4.5 cm
      high;
    - ridges (flat crests 3-10 cm wide, 2-6 cm high, flanks 19-35 deg) and holes (6-10 cm wide,
      3.5-5 cm deep, vertical walls) that the flat foot, whose best ground is flat, must avoid.

    Raised features merge by their maximum, bowls carve by their minimum; no flank is steeper
    than ``flank[1]`` (35 deg) outside the holes.
    """

    flank: tuple[float, float] = (0.35, 0.7)  # [-] ridge flank gradient (19-35 deg)
    station_spacing: float = 0.25  # [m] between features along a foot track
    mix: tuple[float, float, float, float] = (0.4, 0.4, 0.1, 0.1)  # bowl, hump, ridge, hole
    on_track: float = 0.03  # [m] half of the centres within this of a foot track,
    beside: tuple[float, float] = (0.05, 0.15)  # [m] the other half this far beside it
    bowl_radius: tuple[float, float] = (0.12, 0.15)  # [m]
    bowl_curvature: tuple[float, float] = (2.8, 3.0)  # [1/m] 2 D / R^2
    hump_half_width: tuple[float, float] = (0.10, 0.15)  # [m]
    hump_curvature: tuple[float, float] = (3.0, 4.0)  # [1/m] 2 H / R^2, along the sole
    hump_length: tuple[float, float] = (0.15, 0.30)  # [m] of the crest line, across the path
    hump_heading: float = 0.26  # [rad] the crest's largest turn from across the path (15 deg)
    crest_width: tuple[float, float] = (0.03, 0.10)  # [m]
    crest_height: tuple[float, float] = (0.02, 0.06)  # [m]
    ridge_length: tuple[float, float] = (0.15, 0.25)  # [m] of the crest line
    # holes: half round, half slots
    hole_width: tuple[float, float] = (0.06, 0.10)  # [m]
    slot_length: tuple[float, float] = (0.14, 0.24)  # [m] end to end
    hole_depth: tuple[float, float] = (0.035, 0.05)  # [m]
    # The step section after the measured one: a plateau up and back down (level steps).
    step_height: tuple[float, float] = (0.02, 0.04)  # [m]

    @property
    def max_height(self) -> float:
        """The highest any feature rises above the ground [m]."""
        hump = self.hump_curvature[1] * self.hump_half_width[1] ** 2 / 2
        return max(self.crest_height[1], hump)

    @property
    def max_hollow_depth(self) -> float:
        """The deepest a bowl goes below the ground [m] (holes go deeper)."""
        return self.bowl_curvature[1] * self.bowl_radius[1] ** 2 / 2


#: The platform's design (:func:`platform`).
DESIGN = PlatformDesign()


def _segment_distance(x, y, cx, cy, heading, half_length):
    """Distance [m] from ``(x, y)`` to the segments of centre ``(cx, cy)``, ``heading`` [rad] and
    ``half_length`` [m] (0: a point); arrays broadcast."""
    u, v = np.cos(heading), np.sin(heading)
    dx, dy = x - cx, y - cy
    t = np.clip(dx * u + dy * v, -half_length, half_length)
    return np.hypot(dx - t * u, dy - t * v)


@dataclass(frozen=True)
class _Canvas:
    """The grid features are drawn on: cell ``[i, j]`` at ``origin + (i, j) * resolution``, and
    the measured section ``((xa, xb), (ya, yb))`` [m] where their centres fall."""

    shape: tuple[int, int]
    origin: tuple[float, float]
    resolution: float
    section: tuple[tuple[float, float], tuple[float, float]]

    def stamp(self, layer, ufunc, cx, cy, reach, profile) -> None:
        """Apply ``profile(x, y, k)`` of features ``k`` (centres ``cx, cy`` [m]) within
        ``reach`` [m] of each centre into ``layer`` with ``ufunc.at`` (``np.maximum`` merges,
        ``np.minimum`` carves): one gather over every feature's window, no loop."""
        r, (x0, y0) = self.resolution, self.origin
        offsets = np.arange(-int(np.ceil(reach / r)), int(np.ceil(reach / r)) + 1)
        ci = np.rint((cx - x0) / r).astype(int)[:, None, None] + offsets[None, :, None]
        cj = np.rint((cy - y0) / r).astype(int)[:, None, None] + offsets[None, None, :]
        ci, cj = np.broadcast_arrays(ci, cj)
        k = np.broadcast_to(np.arange(len(cx))[:, None, None], ci.shape)
        inside = (ci >= 0) & (ci < self.shape[0]) & (cj >= 0) & (cj < self.shape[1])
        ci, cj, k = ci[inside], cj[inside], k[inside]
        ufunc.at(layer, (ci, cj), profile(x0 + ci * r, y0 + cj * r, k))


#: The crawl's foot tracks, y [m] (the standing feet, ``walk.standing_feet``).
FOOT_TRACKS = (0.249, -0.249)


#: The kinds of feature a station holds, in :attr:`PlatformDesign.mix`'s order.
KINDS = ("bowl", "hump", "ridge", "hole")


def _stations(
    canvas: _Canvas, rng: np.random.Generator, d: PlatformDesign
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Feature centres ``(x, y)`` per kind: along each foot track a station every
    ``d.station_spacing`` (+- a quarter of it) over the measured section, each holding one
    feature of a kind drawn by ``d.mix``, half of them on the track (within ``d.on_track``),
    half ``d.beside`` to one side, where a planner reaches them only by moving the foot (the
    alpha_d trade-off). Stations on one track do not overlap, so each feature keeps the shape
    it was designed with."""
    (xa, xb), _ = canvas.section
    inset = d.slot_length[1] / 2 + 0.02
    xs, ys = [], []
    for track in FOOT_TRACKS:
        x = np.arange(xa + inset, xb - inset, d.station_spacing)
        x = x + rng.uniform(-d.station_spacing / 4, d.station_spacing / 4, len(x))
        on = rng.uniform(-d.on_track, d.on_track, len(x))
        beside = rng.choice([-1.0, 1.0], len(x)) * rng.uniform(*d.beside, len(x))
        xs.append(x)
        ys.append(track + np.where(rng.random(len(x)) < 0.5, on, beside))
    x, y = np.concatenate(xs), np.concatenate(ys)
    kind = rng.choice(len(KINDS), len(x), p=np.asarray(d.mix) / np.sum(d.mix))
    return {name: (x[kind == k], y[kind == k]) for k, name in enumerate(KINDS)}


def _humps(canvas: _Canvas, rng: np.random.Generator, d: PlatformDesign, raised, cx, cy) -> None:
    """Parabolic ridges across the path for the soft sole: ``H (1 - dist^2 / R^2)`` over the
    distance to a crest line across x (turned up to ``hump_heading``), merged."""
    n = len(cx)
    half = rng.uniform(*d.hump_half_width, n)
    height = rng.uniform(*d.hump_curvature, n) * half**2 / 2
    length = rng.uniform(*d.hump_length, n)
    heading = np.pi / 2 + rng.uniform(-d.hump_heading, d.hump_heading, n)

    def hump(x, y, k):
        off = _segment_distance(x, y, cx[k], cy[k], heading[k], length[k] / 2)
        return height[k] * np.clip(1.0 - (off / half[k]) ** 2, 0.0, None)

    canvas.stamp(raised, np.maximum, cx, cy, d.hump_length[1] / 2 + d.hump_half_width[1], hump)


def _ridges(canvas: _Canvas, rng: np.random.Generator, d: PlatformDesign, raised, cx, cy) -> None:
    """Ridges: a flat crest, then flanks of gradient g down to the ground (a trapezoid over the
    distance to the crest line), merged."""
    n = len(cx)
    crest, height = rng.uniform(*d.crest_width, n), rng.uniform(*d.crest_height, n)
    g, heading = rng.uniform(*d.flank, n), rng.uniform(0.0, np.pi, n)
    size = rng.uniform(*d.ridge_length, n)
    base = crest / 2 + height / g  # half the width at the ground [m]

    def trapezoid(x, y, k):
        off = _segment_distance(x, y, cx[k], cy[k], heading[k], size[k] / 2)
        return np.clip((base[k] - off) * g[k], 0.0, height[k])

    reach = d.ridge_length[1] / 2 + d.crest_width[1] / 2 + d.crest_height[1] / d.flank[0]
    canvas.stamp(raised, np.maximum, cx, cy, reach, trapezoid)


def _bowls(canvas: _Canvas, rng: np.random.Generator, d: PlatformDesign, cx, cy) -> np.ndarray:
    """Paraboloid bowls for the ball, ``-D (1 - r^2 / R^2)`` with ``2 D / R^2`` drawn in
    ``bowl_curvature``; beyond the rim the wall goes on up at the rim's gradient ``2 D / R``, so
    that a bowl carves into a raised feature it meets (the minimum) no steeper than that;
    ``+inf`` where no bowl reaches."""
    n = len(cx)
    radius = rng.uniform(*d.bowl_radius, n)
    depth = rng.uniform(*d.bowl_curvature, n) * radius**2 / 2
    rim = 2 * depth / radius  # the wall's gradient at the rim (<= 0.45)

    def bowl(x, y, k):
        r = np.hypot(x - cx[k], y - cy[k])
        inner = -depth[k] * (1.0 - (r / radius[k]) ** 2)
        return np.where(r < radius[k], inner, rim[k] * (r - radius[k]))

    carved = np.full(canvas.shape, np.inf)
    canvas.stamp(carved, np.minimum, cx, cy, d.bowl_radius[1] + 0.1, bowl)
    return carved


def _holes(canvas: _Canvas, rng: np.random.Generator, d: PlatformDesign, cx, cy) -> np.ndarray:
    """Holes with vertical walls wholly inside the section, half round (diameter = width), half
    slots (a width, a length end to end, a heading): their bottom heights, ``+inf`` elsewhere."""
    n = len(cx)
    width = rng.uniform(*d.hole_width, n)
    length = np.concatenate([width[: n // 2], rng.uniform(*d.slot_length, n - n // 2)])
    heading, depth = rng.uniform(0.0, np.pi, n), rng.uniform(*d.hole_depth, n)
    # Holes stay apart (4 cm of ground between their bounding circles), so that every hole is
    # as wide as drawn: a later hole too near an earlier kept one is dropped.
    gap = np.hypot(cx[:, None] - cx[None, :], cy[:, None] - cy[None, :])
    gap = gap - (length[:, None] + length[None, :]) / 2
    keep = np.ones(n, dtype=bool)
    for k in range(1, n):  # a few dozen holes
        keep[k] = bool(np.all(gap[k, :k][keep[:k]] >= 0.04))
    cx, cy, width, length, heading, depth = (
        v[keep] for v in (cx, cy, width, length, heading, depth)
    )
    half = np.maximum(length - width, 0.0) / 2  # half the slot's centre line [m]

    def hole(x, y, k):
        off = _segment_distance(x, y, cx[k], cy[k], heading[k], half[k])
        return np.where(off < width[k] / 2, -depth[k], np.inf)

    bottom = np.full(canvas.shape, np.inf)
    canvas.stamp(bottom, np.minimum, cx, cy, d.slot_length[1] / 2, hole)
    return bottom


def platform(
    seed: int = 0, resolution: float = 0.01, design: PlatformDesign | None = None
) -> Heightfield:
    """The seeded terrain platform on flat ground; the robot starts at world (0, 0), heading +x.

    The platform spans x in [PLATFORM_START, PLATFORM_START + PLATFORM_LENGTH], y in
    [-PLATFORM_WIDTH / 2, PLATFORM_WIDTH / 2]. Its first :data:`MEASURED_LENGTH` (the measured
    section, :func:`measured_section`) holds the features of :data:`DESIGN` on the ground
    level, along the foot tracks, with no level step: humps and ridges merged, bowls carved
    into them, the whole brought down to the ground at the section's border no steeper than
    35 deg, then the holes cut. The rest, the step section, is a plateau
    (:attr:`PlatformDesign.step_height`) from 0.1 m after the measured section to the
    platform's end, vertical edges, to be reported on its own. The ground elsewhere (the
    robot's spawn area included) is flat at 0. ``design``: another :class:`PlatformDesign`
    (stored runs are keyed by :data:`PLATFORM_VERSION`, :data:`DESIGN`'s version, only).
    """
    d, rng = design or DESIGN, np.random.default_rng(seed)
    x0, y0 = -MARGIN_BEHIND, -(PLATFORM_WIDTH / 2 + MARGIN_SIDE)
    length = MARGIN_BEHIND + PLATFORM_START + PLATFORM_LENGTH + MARGIN_AHEAD
    width = PLATFORM_WIDTH + 2 * MARGIN_SIDE
    sx, sy = round(length / resolution) + 1, round(width / resolution) + 1
    (xa, xb), (ya, yb) = measured_section(), (-PLATFORM_WIDTH / 2, PLATFORM_WIDTH / 2)
    canvas = _Canvas((sx, sy), (x0, y0), resolution, ((xa, xb), (ya, yb)))
    x = x0 + np.arange(sx)[:, None] * resolution
    y = y0 + np.arange(sy)[None, :] * resolution
    raised = np.zeros((sx, sy))
    stations = _stations(canvas, rng, d)
    _humps(canvas, rng, d, raised, *stations["hump"])
    _ridges(canvas, rng, d, raised, *stations["ridge"])
    h = np.minimum(raised, _bowls(canvas, rng, d, *stations["bowl"]))
    inside = np.maximum(np.minimum(np.minimum(x - xa, xb - x), np.minimum(y - ya, yb - y)), 0.0)
    h = np.clip(h, -d.flank[1] * inside, d.flank[1] * inside)  # down to the ground at the border
    bottom = _holes(canvas, rng, d, *stations["hole"])
    h = np.where(np.isfinite(bottom), bottom, h)
    plateau = (x >= xb + 0.1) & (x <= PLATFORM_START + PLATFORM_LENGTH) & (np.abs(y) <= yb)
    h = np.where(plateau, rng.uniform(*d.step_height), h)
    return Heightfield(h, resolution, (x0, y0))


def feature_field(
    kind: str, centre: tuple[float, float], design: PlatformDesign | None = None, seed: int = 0
) -> Heightfield:
    """Flat ground (1 cm cells, 2 m x 2 m around ``centre``) with one feature of ``kind`` (one
    of :data:`KINDS`) centred at ``centre`` [m], its parameters drawn from ``design``'s ranges
    as the platform draws them (``seed``): the small case on which a kind's effect on each
    foot's cost is measured (:func:`replicate.sim.density.feature_response`)."""
    if kind not in KINDS:
        raise ValueError(f"unknown feature kind {kind!r}; kinds are {KINDS}")
    d, rng, r = design or DESIGN, np.random.default_rng(seed), 0.01
    n = round(2.0 / r) + 1
    origin = (centre[0] - 1.0, centre[1] - 1.0)
    canvas = _Canvas((n, n), origin, r, ((centre[0] - 1, centre[0] + 1),) * 2)
    cx, cy = np.array([centre[0]]), np.array([centre[1]])
    h = np.zeros((n, n))
    if kind == "bowl":
        h = np.minimum(h, _bowls(canvas, rng, d, cx, cy))
    elif kind == "hump":
        _humps(canvas, rng, d, h, cx, cy)
    elif kind == "ridge":
        _ridges(canvas, rng, d, h, cx, cy)
    else:
        bottom = _holes(canvas, rng, d, cx, cy)
        h = np.where(np.isfinite(bottom), bottom, h)
    return Heightfield(h, r, origin)


def measured_section() -> tuple[float, float]:
    """World x range of the platform's measured section [m]: features, no level step."""
    return PLATFORM_START, PLATFORM_START + MEASURED_LENGTH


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
    # Bullet's friction of a contact is the product of both bodies' (btManifoldResult): the
    # terrain's 1.0 makes a foot's own (robot.FRICTION, 0.8) the pair's, as documented; with
    # 0.8 here it was 0.64 (tests/test_sim.py measures it on PyBullet's state).
    pb.changeDynamics(body, -1, lateralFriction=TERRAIN_FRICTION, physicsClientId=client)
    return body
