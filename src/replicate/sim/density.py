"""How often a terrain's features matter where a crawl puts its feet (issue 14; paper Sec. VI).

The paper's platform is built so that the foot shape matters: "convex surfaces and holes that act
as concave terrain patches". Whether a simulated platform does is measured here with the exact
oracle's cost (``J_CNN = a_K J_K + a_e J_e``, eq. 9, on the 0-255 label scale of
:class:`replicate.labels.LabelSpec`): at every nominal foothold of a straight crawl, the cost of
the nominal cell on the terrain is compared with the same cell's cost on flat ground, on the
fractional class index of the class table (the planners' scale).
A nominal *meets a feature* when, for at least one foot, its cost is at least one class above
flat ground (or infeasible): there a planner that knows the foot has a reason to move it.

The nominal footholds are those of :mod:`replicate.sim.gait`'s crawl on the reference: each leg's
standing foot position (:func:`replicate.sim.walk_checks.spawn_feet`) plus one step length per
step, and each leg's hip where the base stands when it plans (half a step behind the nominal, as
after the base's shift). The planner's 40 x 40 hip-centred map is sampled from the heightfield
itself (bilinear, as PyBullet's triangles; no map noise or occlusion), heights relative to the
hip at the standing hip height above the patch's median ground.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from replicate.cost import argmin_cell, distance_cost
from replicate.foot import FootShape, get_foot
from replicate.kinematics import LEGS, leg_kinematics, standing_pose
from replicate.labels import LabelSpec
from replicate.maps import grid, mirror_map, position_cell
from replicate.planner import OraclePlanner
from replicate.rebalance import ClassTable, default_class_table
from replicate.sim.walk_checks import spawn_feet
from replicate.sim.world import Heightfield, feature_field, measured_section

__all__ = [
    "FEET",
    "ChoiceDensity",
    "CostDensity",
    "crawl_nominals",
    "feature_response",
    "hip_patch",
    "nominal_choice_density",
    "nominal_cost_density",
    "oracle_levels",
    "standing_hip_height",
]

if TYPE_CHECKING:
    from replicate.planner import OraclePlanner
    from replicate.sim.world import PlatformDesign

#: The planner's map: cells per side and cell size [m] (docs/conventions.md).
PATCH_CELLS, PATCH_RESOLUTION = 40, 0.02
#: The feet compared (the simulation's three).
FEET = ("ball", "flat", "soft")


def standing_hip_height() -> float:
    """The hip's height above the ground in the standing pose [m]: the FOOT frame's depth below
    the hip plus the contact offset (about 0.54 m)."""
    kin = leg_kinematics("LF")
    return float(-kin.forward(standing_pose("LF")[None])[0][2] + kin.contact_offset)


def crawl_nominals(
    distance: float = 2.5,
    step_length: float = 0.16,
    start: tuple[float, float] = (0.0, 0.0),
    x_range: tuple[float, float] | None = None,
) -> pd.DataFrame:
    """The nominal footholds of a straight crawl along +x over ``distance`` [m] of the base.

    Leg ``leg``'s ``k``-th nominal (k = 1, 2, ...) is its standing foot position plus ``k``
    step lengths; it is planned with the base at ``start + (k - 1/2) step_length`` (the gait's
    nominal lies half a step ahead of the leg's standing offset after the shift). Steps are kept
    while that base position is within ``distance``, then only nominals with x in ``x_range``.

    Returns
    -------
    DataFrame
        One row per nominal: ``leg``, ``step`` (k), ``x``, ``y`` [m] (world) and the hip's
        ``hip_x``, ``hip_y`` [m] when it is planned.
    """
    start_xy = np.asarray(start, dtype=float)
    feet = spawn_feet(start_xy, 0.0)[:, :2]  # (4, 2) standing foot positions
    hips = np.stack([leg_kinematics(leg).hip[:2] for leg in LEGS])  # (4, 2) base frame
    k = np.arange(1, int(np.floor(distance / step_length + 0.5)) + 1)  # (K,)
    ahead = np.array([1.0, 0.0]) * step_length
    nominal = feet[:, None, :] + k[None, :, None] * ahead  # (4, K, 2)
    base = start_xy + (k[:, None] - 0.5) * ahead  # (K, 2)
    hip = base[None, :, :] + hips[:, None, :]  # (4, K, 2)
    table = pd.DataFrame(
        {
            "leg": np.repeat(LEGS, len(k)),
            "step": np.tile(k, len(LEGS)),
            "x": nominal[..., 0].ravel(),
            "y": nominal[..., 1].ravel(),
            "hip_x": hip[..., 0].ravel(),
            "hip_y": hip[..., 1].ravel(),
        }
    )
    if x_range is not None:
        table = table[(table["x"] >= x_range[0]) & (table["x"] <= x_range[1])]
    return table.sort_values(["step", "leg"], kind="stable").reset_index(drop=True)


def hip_patch(field: Heightfield, hip_xy: tuple[float, float]) -> np.ndarray:
    """The 40 x 40 map (2 cm) centred on the hip, heights relative to the hip [m]: the hip at
    :func:`standing_hip_height` above the patch's median ground."""
    x, y = grid((PATCH_CELLS, PATCH_CELLS), PATCH_RESOLUTION)
    heights = field.height_at(hip_xy[0] + x, hip_xy[1] + y)
    return heights - (float(np.median(heights)) + standing_hip_height())


@dataclass(frozen=True)
class CostDensity:
    """Costs at a crawl's nominal footholds on a terrain and on flat ground, per foot."""

    nominals: pd.DataFrame  # one row per nominal; per foot: <foot>_level, <foot>_flat_level,
    # <foot>_classes (classes above flat ground, inf where infeasible on the terrain)
    feet: tuple[str, ...]

    def above(self, foot: str) -> np.ndarray:
        """Whether each nominal costs ``foot`` at least one class more than flat ground."""
        return self.nominals[f"{foot}_classes"].to_numpy() >= 1.0

    @property
    def share(self) -> float:
        """The share of nominals at least one class above flat ground for at least one foot."""
        if not len(self.nominals):
            return float("nan")
        return float(np.any([self.above(f) for f in self.feet], axis=0).mean())

    @property
    def shape_share(self) -> float:
        """The share of nominals where the feet disagree: the terrain raises one foot's cost at
        least one class more than another's (over their difference on flat ground), or makes
        the cell infeasible for some feet only. Where the feet agree, a foot-aware planner has
        no more reason to move than a point-contact one."""
        if not len(self.nominals):
            return float("nan")
        above = np.stack([self.nominals[f"{f}_classes"].to_numpy() for f in self.feet], axis=1)
        infeasible = np.isinf(above)
        some = infeasible.any(axis=1) & ~infeasible.all(axis=1)
        finite = np.where(infeasible, np.nan, above)
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all infeasible: all-NaN rows
            spread = np.nanmax(finite, axis=1) - np.nanmin(finite, axis=1)
        return float((some | (np.nan_to_num(spread) >= 1.0)).mean())

    def shares(self) -> dict[str, float]:
        """That share per foot, ``"any"`` (:attr:`share`) and ``"shape"`` (:attr:`shape_share`)."""
        out = {f: float(self.above(f).mean()) if len(self.nominals) else np.nan for f in self.feet}
        return out | {"any": self.share, "shape": self.shape_share}


def oracle_levels(
    elevation: np.ndarray, feet: Sequence[FootShape], leg: str, spec: LabelSpec
) -> list[np.ndarray]:
    """The exact oracle's cost maps of a hip-centred map (:class:`replicate.planner.
    OraclePlanner`'s ``cost_map``, on the label scale): ``J_CNN`` (eq. 9) on the LF-mirrored map,
    mirrored back to ``leg``'s frame, one ``(sx, sy)`` map per foot."""
    lf = mirror_map(elevation, leg)
    return [
        mirror_map(spec.scale(c), leg) for c in spec.joint_costs(lf, feet, "LF", PATCH_RESOLUTION)
    ]


def _classes(levels: np.ndarray, table: ClassTable) -> np.ndarray:
    """Label-scale costs on the planners' scale, the fractional class index of ``table``
    (:meth:`~replicate.rebalance.ClassTable.fractional_classes`); ``inf`` where infeasible."""
    return table.fractional_classes(levels)


def nominal_cost_density(
    field: Heightfield,
    nominals: pd.DataFrame | None = None,
    feet: Sequence[str] = FEET,
    spec: LabelSpec | None = None,
    table: ClassTable | None = None,
) -> CostDensity:
    """The exact oracle's cost at each nominal foothold on ``field`` against flat ground.

    Parameters
    ----------
    field : Heightfield
        The terrain (world frame, heights [m]).
    nominals : DataFrame, optional
        Rows with ``leg``, ``x``, ``y``, ``hip_x``, ``hip_y`` [m] (:func:`crawl_nominals`); by
        default the crawl's nominals over 2.5 m within the platform's measured section.
    feet : sequence of str
        Foot presets (:func:`replicate.foot.get_foot`).
    spec : LabelSpec, optional
        The label scale and eq. 9's weights (a network's: :meth:`replicate.planner.
        OraclePlanner.from_checkpoint`'s ``spec``); :class:`~replicate.labels.LabelSpec`'s
        defaults when None.
    table : ClassTable, optional
        The class table whose fractional class index measures "a class above" (a network's:
        :meth:`replicate.planner.OraclePlanner.from_checkpoint`'s ``table``); the ``default``
        profile's boundaries over the spec's cost range when None
        (:func:`replicate.rebalance.default_class_table`).

    Returns
    -------
    CostDensity
        Per nominal and foot: the label-scale cost on the terrain and on flat ground, and how
        many classes it lies above flat ground; :attr:`CostDensity.share` is the issue's number.
    """
    spec = spec or LabelSpec()
    table = table or default_class_table(spec.cost_range)
    shapes = [get_foot(f) for f in feet]
    if nominals is None:
        nominals = crawl_nominals(x_range=measured_section())
    table_out = nominals.reset_index(drop=True).copy()
    flat = np.full((PATCH_CELLS, PATCH_CELLS), -standing_hip_height())
    levels = np.full((len(table_out), 2, len(shapes)), np.inf)  # (N, terrain / flat, feet)
    flat_cache: dict[tuple[str, tuple[int, int]], list[float]] = {}
    shape = (PATCH_CELLS, PATCH_CELLS)
    for n, row in enumerate(table_out.itertuples(index=False)):  # one map per nominal
        offset = (row.x - row.hip_x, row.y - row.hip_y)
        cell = position_cell(offset, shape, PATCH_RESOLUTION)
        patch = hip_patch(field, (row.hip_x, row.hip_y))
        levels[n, 0] = [c[cell] for c in oracle_levels(patch, shapes, row.leg, spec)]
        key = (row.leg, cell)
        if key not in flat_cache:
            flat_cache[key] = [c[cell] for c in oracle_levels(flat, shapes, row.leg, spec)]
        levels[n, 1] = flat_cache[key]
    classes = _classes(levels, table)
    with np.errstate(invalid="ignore"):  # inf - inf: infeasible on flat ground too
        above = np.where(np.isinf(classes[:, 0]), np.inf, classes[:, 0] - classes[:, 1])
    for k, foot in enumerate(feet):
        table_out[f"{foot}_level"] = levels[:, 0, k]
        table_out[f"{foot}_flat_level"] = levels[:, 1, k]
        table_out[f"{foot}_classes"] = above[:, k]
    return CostDensity(table_out, tuple(feet))


@dataclass(frozen=True)
class ChoiceDensity:
    """What the exact oracle would do at each nominal of a crawl, per foot (issue 25): the
    smoothed cost of the nominal cell and of the best cell near it, on the fractional class
    index, and the oracle planner's choice (eq. 1 with the distance term)."""

    nominals: pd.DataFrame  # per foot: <foot>_nominal_class, <foot>_best_near_class,
    # <foot>_flat_class (the nominal cell on flat ground), <foot>_choice_x, <foot>_choice_y
    # (the choice's offset from the nominal [m])
    feet: tuple[str, ...]
    radius: float  # [m] of "near"

    def better_near(self, foot: str) -> np.ndarray:
        """Whether a cell within :attr:`radius` costs ``foot`` at least one class less than the
        nominal cell (both after the 5 x 5 average the planners apply)."""
        n = self.nominals
        gain = n[f"{foot}_nominal_class"].to_numpy() - n[f"{foot}_best_near_class"].to_numpy()
        with np.errstate(invalid="ignore"):
            return np.nan_to_num(gain, nan=0.0, posinf=0.0) >= 1.0

    def beats_flat(self, foot: str) -> np.ndarray:
        """Whether a cell within :attr:`radius` costs ``foot`` at least one class less than
        flat ground does: terrain that rewards the foot, not only a bad nominal to leave."""
        n = self.nominals
        gain = n[f"{foot}_flat_class"].to_numpy() - n[f"{foot}_best_near_class"].to_numpy()
        with np.errstate(invalid="ignore"):
            return np.nan_to_num(gain, nan=0.0, posinf=0.0) >= 1.0

    def apart(self, a: str = "ball", b: str = "soft", distance: float = 0.03) -> np.ndarray:
        """Whether the oracle's choices for feet ``a`` and ``b`` lie more than ``distance``
        [m] apart: foot specificity."""
        n = self.nominals
        dx = n[f"{a}_choice_x"].to_numpy() - n[f"{b}_choice_x"].to_numpy()
        dy = n[f"{a}_choice_y"].to_numpy() - n[f"{b}_choice_y"].to_numpy()
        return np.hypot(dx, dy) > distance + 1e-9

    def shares(self) -> dict[str, float]:
        """``better_<foot>``: the share of nominals with a cell within :attr:`radius` a class
        below the nominal's; ``specificity``: the share where the ball's and the soft foot's
        choices are more than 3 cm apart (when both feet were measured); ``moved_<foot>``: the
        share of the oracle's choices more than 3 cm from the nominal; ``beats_flat_<foot>``:
        the share with a cell within :attr:`radius` a class below flat ground's cost."""
        if not len(self.nominals):
            return {}
        out = {f"better_{f}": float(self.better_near(f).mean()) for f in self.feet}
        out |= {f"beats_flat_{f}": float(self.beats_flat(f).mean()) for f in self.feet}
        for f in self.feet:
            n = self.nominals
            moved = np.hypot(n[f"{f}_choice_x"], n[f"{f}_choice_y"]) > 0.03 + 1e-9
            out[f"moved_{f}"] = float(np.mean(moved))
        if {"ball", "soft"} <= set(self.feet):
            out["specificity"] = float(self.apart().mean())
        return out


def nominal_choice_density(
    field: Heightfield,
    nominals: pd.DataFrame | None = None,
    feet: Sequence[str] = FEET,
    oracle: OraclePlanner | None = None,
    noise: float = 0.0,
    seed: int = 0,
    radius: float = 0.05,
) -> ChoiceDensity:
    """At each nominal of a crawl on ``field``: per foot, the exact oracle's smoothed class cost
    at the nominal cell and its lowest within ``radius`` [m], and the oracle planner's choice.

    ``noise`` [m]: Gaussian height noise per map cell, as the walk's ray-cast map
    (``WalkConfig.map_noise``; one draw per nominal map, ``seed``); the costs and choices are
    then those of the noisy map, what a planner would see, and flat ground's reference gets the
    same draw. ``oracle``: the planner whose
    label spec, class table, ``alpha_d`` and smoothing are used (:class:`~replicate.planner.
    OraclePlanner`'s defaults when None)."""

    oracle = oracle or OraclePlanner()
    shapes = [get_foot(f) for f in feet]
    if nominals is None:
        nominals = crawl_nominals(x_range=measured_section())
    out = nominals.reset_index(drop=True).copy()
    rng = np.random.default_rng(seed)
    shape = (PATCH_CELLS, PATCH_CELLS)
    x, y = grid(shape, PATCH_RESOLUTION)
    values = np.full((len(out), len(shapes), 5), np.nan)
    level = np.full(shape, -standing_hip_height())
    flat_cache: dict[tuple[str, tuple[int, int], int], float] = {}
    for n, row in enumerate(out.itertuples(index=False)):  # one map per nominal
        patch, flat = hip_patch(field, (row.hip_x, row.hip_y)), level
        if noise > 0:  # the same noise on the terrain and on its flat-ground reference
            draw = rng.normal(0.0, noise, patch.shape)
            patch, flat = patch + draw, level + draw
        offset = (row.x - row.hip_x, row.y - row.hip_y)
        cell = position_cell(offset, shape, PATCH_RESOLUTION)
        near = np.hypot(x - x[cell], y - y[cell]) <= radius + 1e-9
        distance = distance_cost(shape, cell, oracle.alpha_d, PATCH_RESOLUTION)
        for k, foot in enumerate(shapes):
            total = oracle.total_map(patch, cell, foot, row.leg)
            smoothed = total - distance
            best = argmin_cell(total)
            choice = (np.nan, np.nan) if best is None else (x[best] - x[cell], y[best] - y[cell])
            key = (row.leg, cell, k)
            if noise > 0 or key not in flat_cache:
                flat_total = oracle.total_map(flat, cell, foot, row.leg)
                flat_cache[key] = float((flat_total - distance)[cell])
            lowest = np.min(np.where(near, smoothed, np.inf))
            values[n, k] = (smoothed[cell], lowest, flat_cache[key], *choice)
    for k, foot in enumerate(feet):
        out[f"{foot}_nominal_class"] = values[:, k, 0]
        out[f"{foot}_best_near_class"] = values[:, k, 1]
        out[f"{foot}_flat_class"] = values[:, k, 2]
        out[f"{foot}_choice_x"] = values[:, k, 3]
        out[f"{foot}_choice_y"] = values[:, k, 4]
    return ChoiceDensity(out, tuple(feet), radius)


def feature_response(
    kind: str,
    oracle: OraclePlanner | None = None,
    feet: Sequence[str] = FEET,
    design: PlatformDesign | None = None,
    seeds: Sequence[int] = (0, 1, 2),
    leg: str = "LF",
) -> pd.DataFrame:
    """The small case behind the platform's design (issue 25): one feature of ``kind`` centred
    on a nominal foothold of flat ground (:func:`replicate.sim.world.feature_field`, one draw
    per seed), and per foot the exact oracle's smoothed cost there on the class index: at the
    nominal cell, the lowest within 5 cm, on flat ground, and ``gain`` = flat ground minus that
    lowest (positive: the feature rewards the foot). One row per (seed, foot)."""

    oracle = oracle or OraclePlanner()
    kin = leg_kinematics(leg)
    foot_offset = kin.forward(standing_pose(leg)[None])[0][:2] - kin.hip[:2]
    nominals = pd.DataFrame(
        {
            "leg": [leg],
            "x": [0.0],
            "y": [0.0],
            "hip_x": [-foot_offset[0]],
            "hip_y": [-foot_offset[1]],
        }
    )
    rows = []
    for seed in seeds:
        field = feature_field(kind, (0.0, 0.0), design, seed)
        choices = nominal_choice_density(field, nominals, feet, oracle).nominals.iloc[0]
        for foot in feet:
            best, flat = choices[f"{foot}_best_near_class"], choices[f"{foot}_flat_class"]
            rows.append(
                {
                    "kind": kind,
                    "seed": seed,
                    "foot": foot,
                    "nominal_class": choices[f"{foot}_nominal_class"],
                    "best_within_5cm": best,
                    "flat_ground": flat,
                    "gain": flat - best,
                }
            )
    return pd.DataFrame(rows)
