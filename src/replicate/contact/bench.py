"""The grip bench's protocol, the same in both engines: how far a foothold holds a loaded sole.

A foot (:func:`replicate.contact.rig.rig`) is set 1 mm above a candidate cell's footprint, its
sole's centre over the footprint's centre as the cost model places it
(:meth:`replicate.foot.FootShape.footprint_window`), on the terrain the walk would build there: the
elevation patch resampled bilinearly onto :data:`TERRAIN_RESOLUTION` cells (the platform's; a
caller may hand the walk's own heightfield instead, ``terrain=``). It is then

1. **loaded**: a vertical force through the hinge point ramps from 0 to ``load_n`` over
   :attr:`Ramp.load_s` and is held for :attr:`Ramp.hold_s` (``settle_m``: how far the sole's
   reference point, the centre of its bottom, moved horizontally meanwhile; ``contacts``: the
   foot's contact points with the terrain at the end);
2. **pushed** (the ``"slide"`` rig: the shank's attitude held, the foot's passive joints free):
   in each of :data:`DIRECTIONS` horizontal directions, from the loaded state, a horizontal force
   through the hinge point ramps up until the reference point has moved :data:`SLIDE_DISTANCE`
   from where it settled; ``slide_ratio`` is that force over the load, the least over the
   directions (``slide_direction_deg``: which, 0 = +x, the footprint's long axis, counter-
   clockwise), ``inf`` when the sole held :data:`SLIDE_CAP` times the load;
3. **tipped** (the ``"tip"`` rig: the shank free to turn about the hinge point): about +-x and
   +-y, a moment on the shank ramps up until the sole has turned :data:`TIP_ANGLE` from its
   settled attitude; ``tip_moment_nm`` is the least of the four [N m] (``tip_axis``: which),
   ``inf`` beyond :data:`TIP_CAP` times ``load_n x L / 2``.

The ramps (:class:`Ramp`) run twice: fast, to find roughly where the sole lets go, then from the
settled state again, fast to :attr:`Ramp.restart` of that and slowly on, so that the result is
the quasi-static one: halving both rates changes it by less than 2 % (tests/test_contact.py).
The passive joints' springs are the walk's explicit ``tau = -k q - d qdot``
(:data:`replicate.sim.feet.SPRINGS`), applied every step in both engines.
"""

from __future__ import annotations

import math
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from functools import partial

import numpy as np

from replicate.contact.rig import Rig, rig
from replicate.environ import exit_with_parent, simulation_processes
from replicate.foot import FootShape, get_foot
from replicate.maps import cell_position, check_resolution
from replicate.sim.world import Heightfield

__all__ = [
    "DIRECTIONS",
    "ENGINES",
    "POINT_CONTACT",
    "RAMP",
    "SLIDE_CAP",
    "SLIDE_DISTANCE",
    "STANCE_LOAD_N",
    "TERRAIN_RESOLUTION",
    "TIP_ANGLE",
    "TIP_CAP",
    "GripResult",
    "Ramp",
    "bench_terrain",
    "footprint_centre",
    "grip_margin",
    "grip_margins",
    "make_bench",
]

#: The engines a bench runs in.
ENGINES = ("pybullet", "mujoco")
#: The walk's mean stance load [N]: the mean normal force of a loaded foot (> 30 N, the walk's
#: touchdown force) over 1.2 m baseline walks, seed 0, on flat ground and on the platform:
#: 148 N (ball), 151 N (flat), 153-156 N (soft), on PyBullet's contact forces (docs/grip.md).
STANCE_LOAD_N = 150.0
#: How far the sole's reference point moves before it counts as slid [m], and how far it turns
#: before it counts as tipped [rad].
SLIDE_DISTANCE = 0.01
TIP_ANGLE = math.radians(5.0)
#: Horizontal push directions, evenly spaced from +x.
DIRECTIONS = 8
#: Largest push, in multiples of the load, and largest moment, in multiples of load x L / 2.
SLIDE_CAP = 3.0
TIP_CAP = 2.0
#: Cell size of the terrain the bench builds from a patch [m]: the platform's (the walk's).
TERRAIN_RESOLUTION = 0.01
#: Half-extents of the bench's terrain around the footprint's centre [m].
HALF_EXTENT = (0.2, 0.15)
CLEARANCE = 0.001  # [m] the sole's lowest sphere above the terrain before loading
#: ``tip_axis`` of a foot whose tip test is not simulated (the ball: a sphere, no moment).
POINT_CONTACT = "none: point contact"


@dataclass(frozen=True)
class Ramp:
    """How the bench's forces grow: the load's ramp and hold [s]; the push's and the moment's
    fast and slow rates [multiples of the load, or of load x L / 2, per second]; where the slow
    pass starts (a fraction of what the fast pass found) and how long it holds there first."""

    load_s: float = 0.3
    hold_s: float = 0.3
    fast: float = 2.0
    slow: float = 0.1
    restart: float = 0.85
    restart_hold_s: float = 0.05

    def halved(self) -> Ramp:
        """Every rate halved, every duration doubled."""
        return Ramp(
            2 * self.load_s,
            2 * self.hold_s,
            self.fast / 2,
            self.slow / 2,
            self.restart,
            2 * self.restart_hold_s,
        )


RAMP = Ramp()


@dataclass(frozen=True)
class GripResult:
    """One cell's grip (see the module docstring for each field's definition)."""

    slide_ratio: float
    slide_direction_deg: float
    tip_moment_nm: float
    contacts: int
    settle_m: float
    tip_axis: str = ""
    slide_ratios: tuple[float, ...] = field(default_factory=tuple)  # per direction
    tip_moments: tuple[float, ...] = field(default_factory=tuple)  # +y, -y, +x, -x [N m]
    engine: str = ""
    foot: str = ""
    mu: float = math.nan
    load_n: float = math.nan

    def as_dict(self) -> dict:
        return asdict(self)


def footprint_centre(
    cell: tuple[int, int], shape: tuple[int, int], resolution: float, foot: FootShape
) -> tuple[float, float]:
    """Map-frame ``(x, y)`` of the footprint's centre when its candidate cell is ``cell`` [m]:
    the cost model's window (:meth:`FootShape.footprint_window`), whose centre falls on a cell
    border along an axis with an even cell count."""
    (bx, ax), (by, ay) = foot.footprint_window(resolution)
    return cell_position((cell[0] + (ax - bx) / 2, cell[1] + (ay - by) / 2), shape, resolution)


def bench_terrain(
    patch: np.ndarray, centre: tuple[float, float], resolution: float, terrain=None
) -> Heightfield:
    """The bench's terrain: :data:`TERRAIN_RESOLUTION` cells over :data:`HALF_EXTENT` around the
    map-frame point ``centre``, shifted so that ``centre`` is the world origin; heights from
    ``terrain`` (a map-frame :class:`Heightfield`) or the patch, bilinearly (edges repeated)."""
    if terrain is None:
        origin = cell_position((0, 0), patch.shape, resolution)
        terrain = Heightfield(patch, resolution, (float(origin[0]), float(origin[1])))
    r = TERRAIN_RESOLUTION
    nx, ny = (round(2 * e / r) + 1 for e in HALF_EXTENT)
    x = centre[0] - HALF_EXTENT[0] + r * np.arange(nx)
    y = centre[1] - HALF_EXTENT[1] + r * np.arange(ny)
    heights = terrain.height_at(x[:, None], y[None, :])
    return Heightfield(heights, r, (-HALF_EXTENT[0], -HALF_EXTENT[1]))


def make_bench(engine: str, foot_rig: Rig, field_: Heightfield, mu: float):
    """The engine's bench object (:class:`~replicate.contact.pybullet_engine.PyBulletBench` or
    :class:`~replicate.contact.mujoco_engine.MuJoCoBench`)."""
    if engine == "pybullet":
        from replicate.contact.pybullet_engine import PyBulletBench

        return PyBulletBench(foot_rig, field_, mu)
    if engine == "mujoco":
        from replicate.contact.mujoco_engine import MuJoCoBench

        return MuJoCoBench(foot_rig, field_, mu)
    raise ValueError(f"unknown engine {engine!r}; the bench runs in {ENGINES}")


class _Trial:
    """A loaded foot in one engine: steps with the springs applied, measures its sole."""

    def __init__(self, bench, foot_rig: Rig, field_: Heightfield, load: float) -> None:
        self.bench, self.rig, self.load = bench, foot_rig, load
        self.index = {name: i for i, name in enumerate(bench.joints)}
        self.springs = [(self.index[name], k, d) for name, (k, d) in foot_rig.springs.items()]
        self._place(field_)

    def _place(self, field_: Heightfield) -> None:
        """Lower the rig until the foot's lowest sphere is :data:`CLEARANCE` above the
        terrain (checked on a 2 mm grid under every sphere)."""
        up = 1.0
        self.bench.set_positions({"RIG_X": 0.0, "RIG_Y": 0.0, "RIG_Z": up})
        centres, radii = self.bench.spheres()
        offsets = np.linspace(-1.0, 1.0, 11)
        u, v = np.meshgrid(offsets, offsets, indexing="ij")
        inside = u**2 + v**2 <= 1.0
        u, v = u[inside], v[inside]
        px = centres[:, 0, None] + radii[:, None] * u[None]
        py = centres[:, 1, None] + radii[:, None] * v[None]
        ground = field_.height_at(px, py)
        cap = radii[:, None] * np.sqrt(np.clip(1.0 - u**2 - v**2, 0.0, None))[None]
        lowest = centres[:, 2, None] - cap - ground  # the sphere's surface above the ground
        self.bench.set_positions({"RIG_Z": up - float(lowest.min()) + CLEARANCE})

    def forces(self, push: np.ndarray, moment: tuple[str, float] | None = None) -> np.ndarray:
        """Generalised forces: ``push`` (3,) [N] on the slides, ``moment`` on a hinge, and
        the springs' torques on the passive joints."""
        q, qd = self.bench.joint_state()
        out = np.zeros(len(self.bench.joints))
        out[[self.index[n] for n in ("RIG_X", "RIG_Y", "RIG_Z")]] = push
        if moment is not None:
            out[self.index[moment[0]]] = moment[1]
        for i, k, d in self.springs:
            out[i] = -k * q[i] - d * qd[i]
        return out

    def reference(self) -> tuple[np.ndarray, np.ndarray]:
        """The sole's reference point (its bottom's centre) and its attitude."""
        position, rotation = self.bench.link_pose(self.rig.sole_link)
        return position + rotation @ np.array([0.0, 0.0, -self.rig.reference_depth]), rotation

    def settle(self, ramp: Ramp) -> tuple[float, int]:
        """Load the foot; returns (horizontal drift of the reference point [m], contacts)."""
        start, _ = self.reference()
        steps = round(ramp.load_s / self.bench.dt)
        for n in range(steps + round(ramp.hold_s / self.bench.dt)):
            share = min(1.0, (n + 1) / steps)
            self.bench.step(self.forces(np.array([0.0, 0.0, -share * self.load])))
        end, _ = self.reference()
        return float(np.linalg.norm((end - start)[:2])), self.bench.contacts()[0]

    def ramp(self, state, apply, measure, limit: float, cap: float, ramp: Ramp) -> float:
        """The level (multiple of the scale) at which ``measure()`` first reaches ``limit``
        under ``apply(level)``, found by a fast ramp and refined by a slow one from the saved
        ``state``; ``inf`` beyond ``cap``."""
        rough = self._run(state, apply, measure, limit, cap, ramp.fast, math.inf, 0.0, 0.0)
        if not math.isfinite(rough):
            return math.inf
        start = ramp.restart * rough
        while True:
            level = self._run(
                state, apply, measure, limit, cap, ramp.fast, start, ramp.slow, ramp.restart_hold_s
            )
            if level > start or start < 1e-3:
                return level
            start *= ramp.restart  # it let go before the slow pass: start it lower

    def _run(self, state, apply, measure, limit, cap, fast, start, slow, hold) -> float:
        self.bench.restore(state)
        dt, level, held = self.bench.dt, 0.0, 0.0
        while level <= cap:
            if level < start:
                level = min(start, level + fast * dt)
            elif held < hold:
                held += dt
            else:
                level += slow * dt
            self.bench.step(apply(level))
            if measure() >= limit:
                return level
        return math.inf


def _check(patch: np.ndarray, cell, resolution: float, mu: float, load: float) -> np.ndarray:
    patch = np.asarray(patch, dtype=float)
    if patch.ndim != 2 or min(patch.shape) < 2:
        raise ValueError(f"patch must be a 2-D elevation map (axis 0 = x), got {patch.shape}")
    if not np.isfinite(patch).all():
        raise ValueError("patch has NaN or infinite heights: the bench needs the whole terrain")
    i, j = cell
    if not (0 <= i < patch.shape[0] and 0 <= j < patch.shape[1]):
        raise ValueError(f"cell {cell} lies outside the {patch.shape[0]} x {patch.shape[1]} patch")
    check_resolution(resolution)
    for name, value in (("mu", mu), ("load_n", load)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, got {value!r}")
    return patch


def grip_margin(
    patch: np.ndarray,
    cell: tuple[int, int],
    foot: str | FootShape,
    *,
    engine: str = "pybullet",
    mu: float = 0.8,
    load_n: float | None = None,
    resolution: float = 0.02,
    terrain: Heightfield | None = None,
    ramp: Ramp = RAMP,
    directions: tuple[float, ...] | None = None,
    tip: bool = True,
) -> GripResult:
    """The grip of ``foot`` on ``patch``'s candidate cell ``cell`` (module docstring).

    Parameters
    ----------
    patch : (sx, sy) array
        Elevation map [m], axis 0 along the footprint's long axis, cells of ``resolution``.
    cell : (i, j)
        The candidate cell (the cell the cost model writes the footprint's cost to).
    foot : str or FootShape
        A walk foot (``"ball"``, ``"flat"``, ``"soft"``: the walk's own model) or a rigid sole of
        the cost model's shape.
    engine : {"pybullet", "mujoco"}
    mu : float
        Coulomb friction of the foot-terrain pair.
    load_n : float, optional
        Vertical load [N]; :data:`STANCE_LOAD_N` by default.
    terrain : Heightfield, optional
        The terrain in the patch's map frame (e.g. the walk's 1 cm platform); the patch
        resampled by default.
    ramp : Ramp
        The forces' schedule (:data:`RAMP`).
    directions : tuple of float, optional
        Push directions [deg from +x]; the :data:`DIRECTIONS` evenly spaced ones by default.
    tip : bool
        Whether to run the tip test (``tip_moment_nm`` is NaN without it). The ball's is not
        simulated: a sphere passes no moment about its centre in either engine (neither has
        rolling friction; the tip rig's free shank would roll it off any slope), so its tip
        moment is 0 by the contact model, and ``tip_axis`` says so.
    """
    load = STANCE_LOAD_N if load_n is None else load_n
    patch = _check(patch, cell, resolution, mu, load)
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; the bench runs in {ENGINES}")
    shape = foot if isinstance(foot, FootShape) else get_foot(foot)
    centre = footprint_centre(cell, patch.shape, resolution, shape)
    field_ = bench_terrain(patch, centre, resolution, terrain)
    angles = tuple(360.0 * k / DIRECTIONS for k in range(DIRECTIONS))
    angles = angles if directions is None else tuple(float(a) for a in directions)
    slide_rig = rig(foot, "slide")
    ratios, settle, contacts = _slides(engine, slide_rig, field_, mu, load, ramp, angles)
    if not tip:
        moments, axes = np.array([math.nan]), ["not run"]
    elif foot == "ball":
        moments, axes = np.array([0.0]), [POINT_CONTACT]
    else:
        moments, axes = _tips(engine, rig(foot, "tip"), field_, mu, load, ramp, shape.length)
    k, a = int(np.argmin(ratios)), int(np.nanargmin(moments)) if tip else 0
    return GripResult(
        slide_ratio=float(ratios[k]),
        slide_direction_deg=angles[k],
        tip_moment_nm=float(moments[a]),
        contacts=int(contacts),
        settle_m=settle,
        tip_axis=axes[a],
        slide_ratios=tuple(float(r) for r in ratios),
        tip_moments=tuple(float(m) for m in moments),
        engine=engine,
        foot=slide_rig.name,
        mu=float(mu),
        load_n=float(load),
    )


def grip_margins(
    patch: np.ndarray,
    cells: list[tuple[int, int]],
    foot: str | FootShape,
    *,
    workers: int = 1,
    **options,
) -> list[GripResult]:
    """:func:`grip_margin` of each of ``cells`` of ``patch`` (the same ``options``), in
    ``workers`` processes (one simulation per cell and engine; the results do not depend on
    ``workers``), in the order of ``cells``."""
    cells = [(int(i), int(j)) for i, j in cells]
    load = options.get("load_n") or STANCE_LOAD_N
    for cell in cells:  # every cell's problem named before any simulation runs
        _check(patch, cell, options.get("resolution", 0.02), options.get("mu", 0.8), load)
    if workers <= 1 or len(cells) <= 1:
        return [grip_margin(patch, cell, foot, **options) for cell in cells]
    run = partial(grip_margin, patch, foot=foot, **options)
    with (
        simulation_processes(),
        ProcessPoolExecutor(
            min(workers, len(cells)),
            mp_context=mp.get_context("spawn"),
            initializer=exit_with_parent,
        ) as pool,
    ):
        return list(pool.map(run, cells))


def _slides(engine, foot_rig, field_, mu, load, ramp, angles) -> tuple[np.ndarray, float, int]:
    bench = make_bench(engine, foot_rig, field_, mu)
    try:
        trial = _Trial(bench, foot_rig, field_, load)
        settle, contacts = trial.settle(ramp)
        state = bench.save()
        settled, _ = trial.reference()
        ratios = np.empty(len(angles))
        for k, degrees in enumerate(angles):
            angle = math.radians(degrees)
            direction = np.array([math.cos(angle), math.sin(angle), 0.0]) * load

            def apply(level, direction=direction):
                return trial.forces(direction * level - np.array([0.0, 0.0, load]))

            def moved(settled=settled):
                return float(np.linalg.norm((trial.reference()[0] - settled)[:2]))

            ratios[k] = trial.ramp(state, apply, moved, SLIDE_DISTANCE, SLIDE_CAP, ramp)
        return ratios, settle, contacts
    finally:
        bench.close()


def _tips(engine, foot_rig, field_, mu, load, ramp, length) -> tuple[np.ndarray, list[str]]:
    bench = make_bench(engine, foot_rig, field_, mu)
    try:
        trial = _Trial(bench, foot_rig, field_, load)
        trial.settle(ramp)
        state = bench.save()
        _, attitude = trial.reference()
        scale = load * length / 2
        axes = [("RIG_PITCH", 1.0, "+y"), ("RIG_PITCH", -1.0, "-y")]
        axes += [("RIG_ROLL", 1.0, "+x"), ("RIG_ROLL", -1.0, "-x")]
        moments = np.empty(len(axes))
        for n, (hinge, sign, _) in enumerate(axes):

            def apply(level, hinge=hinge, sign=sign):
                return trial.forces(np.array([0.0, 0.0, -load]), (hinge, sign * level * scale))

            def turned(attitude=attitude):
                relative = attitude.T @ trial.reference()[1]
                return math.acos(max(-1.0, min(1.0, (np.trace(relative) - 1) / 2)))

            level = trial.ramp(state, apply, turned, TIP_ANGLE, TIP_CAP, ramp)
            moments[n] = level * scale
        return moments, [name for _, _, name in axes]
    finally:
        bench.close()
