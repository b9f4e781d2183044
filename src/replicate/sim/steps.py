"""Per-step measures of a walk (issue 25, item 4): what each foothold cost the foot that stood on
it, and how the base answered, so that an experiment reads the mechanism, not only the maximum.

The yardstick is one exact oracle per walk (:class:`replicate.planner.OraclePlanner`, the
network's label spec and class table when a checkpoint is given), the same for every planner:

- :func:`terrain_patch`: the true terrain (the heightfield, bilinear, no map noise) on the
  planner's hip-centred grid, heights relative to the hip;
- :func:`cell_measures`: on it, the walking foot's analytic ``J_e`` (eq. 6, times ``a_e``, on the
  label scale: levels) and ``J_CNN`` (eq. 9) on the fractional class index (the planners' scale)
  at given cells;
- :func:`plane_tilt`: free_gait's base roll and pitch for four feet
  (:func:`replicate.sim.gait.stance_orientation`: 0.7 x the rotation of their plane);
- :func:`stance_residuals`: per stance the controller used (one per base shift), the largest
  ``|measured - aimed|`` base roll or pitch while it held that stance's aim;
- :func:`stance_measures`: per foothold row, the slip of the loaded stance that began there
  (full load to the start of unloading) and the tilt residual of the stance that adopted it.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from replicate.cost import CostWeights, cost_from_fit, fit_terrain
from replicate.foot import FLAT, FootShape
from replicate.kinematics import kinematic_cost
from replicate.maps import grid, mirror_index, mirror_map, position_cell
from replicate.planner import OraclePlanner
from replicate.sim import gait
from replicate.sim.world import Heightfield

__all__ = [
    "STANCE_COLUMNS",
    "cell_measures",
    "j_e_at_touchdowns",
    "plane_tilt",
    "stance_measures",
    "stance_residuals",
    "terrain_patch",
]


def terrain_patch(
    field: Heightfield, hip: np.ndarray, cells: int = 40, resolution: float = 0.02
) -> np.ndarray:
    """The true terrain under the planner's hip-centred ``cells x cells`` grid (world-aligned,
    as the walk's maps), heights relative to the hip's ``z`` [m]."""
    x, y = grid((cells, cells), resolution)
    return field.height_at(hip[0] + x, hip[1] + y) - float(hip[2])


def cell_measures(
    oracle: OraclePlanner,
    patch: np.ndarray,
    leg: str,
    foot: FootShape,
    offsets: list[tuple[float, float]],
) -> list[tuple[float, float]]:
    """``(J_e [levels], J_CNN [classes])`` of ``foot`` at each hip-relative ``(x, y)`` offset
    [m] of ``patch`` (``leg``'s frame; computed on its LF mirror, as the planners do); NaN for
    an offset off the map. ``J_e`` is ``a_e J_e`` on the label scale (0..254, not rounded),
    ``J_CNN`` on the fractional class index (``inf``: infeasible)."""
    spec, resolution = oracle.spec, oracle.resolution
    lf = mirror_map(patch, leg)
    fit = fit_terrain(lf, FLAT, resolution)
    j_e = spec.alpha_e * cost_from_fit(fit, foot, CostWeights(), spec.normalisers)
    j_k = kinematic_cost(lf, "LF", resolution, spec.margin_scale)
    levels = spec.scale(j_e)
    classes = oracle.table.fractional_classes(spec.scale(spec.alpha_k * j_k + j_e))
    out = []
    for offset in offsets:
        try:
            cell = mirror_index(position_cell(offset, patch.shape, resolution), patch.shape, leg)
        except ValueError:
            out.append((math.nan, math.nan))
            continue
        out.append((float(levels[cell]), float(classes[cell])))
    return out


def plane_tilt(feet: np.ndarray, nominal_stance: np.ndarray) -> np.ndarray:
    """free_gait's base ``(roll, pitch)`` [rad] for four feet ``(4, 3)``: 0.7 x the roll and
    pitch of the rotation of the nominal stance onto them (:func:`gait.stance_orientation`)."""
    return gait.stance_orientation(np.asarray(feet, dtype=float), nominal_stance)[:2]


#: The columns of a walk's stance table (:func:`stance_residuals`): the footholds row whose
#: touchdown the stance adopted (-1: the start), the swing leg of its shift, when the shift began
#: and ended [s], the base roll and pitch the controller aimed at [rad], the next stance's start
#: [s] and the largest |measured - aimed| base roll or pitch in between [deg].
STANCE_COLUMNS = (
    "after_row",
    "leg",
    "t_start",
    "t_end",
    "roll",
    "pitch",
    "t_next",
    "tilt_residual_deg",
)


def stance_residuals(stances: pd.DataFrame, log: pd.DataFrame) -> pd.DataFrame:
    """The tilt residual of each stance the controller used (one row per base shift).

    At each shift the controller takes its stance feet (the feet targets) and aims the base at
    free_gait's orientation on them (:func:`plane_tilt`: 0.7 x their plane's roll and pitch);
    it holds that aim from the shift's end until the next shift begins. A stance's
    ``tilt_residual_deg`` is the largest ``|measured - aimed|`` base roll or pitch [deg] over the
    log's ticks of that hold: the tilt the footholds added beyond what the feet's plane
    explains, from the stance in use at that instant (not the newest touchdown, which the
    controller adopts only at its next shift). NaN for a stance whose hold has no tick (the walk
    ended in its shift).

    ``stances``: ``after_row``, ``leg``, ``t_start``, ``t_end`` (NaN: the walk ended during the
    shift), ``roll``, ``pitch`` [rad]; ``log``: per tick ``t``, ``roll``, ``pitch``, ``phase``.
    """
    out = pd.DataFrame(stances, columns=list(STANCE_COLUMNS[:6])).reset_index(drop=True)
    n = len(out)
    out["t_next"] = np.append(out["t_start"].to_numpy(float)[1:], math.inf)[:n]
    out["tilt_residual_deg"] = np.nan
    if n == 0:
        return out
    walking = log[log["phase"] != "settle"]
    t = walking["t"].to_numpy(float)
    measured = walking[["roll", "pitch"]].to_numpy(float)
    aimed = out[["roll", "pitch"]].to_numpy(float)
    begin, end = out["t_end"].to_numpy(float), out["t_next"].to_numpy(float)
    stance = np.searchsorted(begin, t, side="right") - 1  # the latest shift ended before tick
    held = (stance >= 0) & np.isfinite(begin[np.maximum(stance, 0)])
    held &= t < end[np.maximum(stance, 0)]
    residual = np.degrees(np.abs(measured[held] - aimed[stance[held]]).max(axis=1))
    worst = np.full(n, -np.inf)
    np.maximum.at(worst, stance[held], residual)
    out["tilt_residual_deg"] = np.where(np.isfinite(worst), worst, np.nan)
    return out


def stance_measures(n_rows: int, slips: pd.DataFrame, stances: pd.DataFrame) -> pd.DataFrame:
    """Per footholds row (``n_rows`` of them): ``slip_m``, the slip of the loaded stance that
    began at that touchdown (from full load to the start of unloading; NaN if the walk ended
    before it did), and ``tilt_residual_deg``, that of the controller's stance that adopted the
    touchdown (:func:`stance_residuals`: the next shift's; NaN if none did). ``slips``: the
    walk's slips with their ``row``; ``stances``: :func:`stance_residuals`' table."""
    out = pd.DataFrame({"slip_m": np.full(n_rows, np.nan), "tilt_residual_deg": np.nan})
    for frame, key, column in (
        (slips, "row", "slip_m"),
        (stances, "after_row", "tilt_residual_deg"),
    ):
        rows = frame[key].to_numpy(int) if len(frame) else np.zeros(0, dtype=int)
        keep = (rows >= 0) & (rows < n_rows)
        out.loc[rows[keep], column] = frame[column].to_numpy(float)[keep]
    return out


def j_e_at_touchdowns(
    footholds: pd.DataFrame, field: Heightfield, oracle: OraclePlanner, foot: FootShape
) -> np.ndarray:
    """``a_e J_e`` [levels] of ``foot`` at each row's touchdown (on the true terrain, the
    planner's grid at the plan's hip): how well another foot would have stood where a walk put
    its feet, the measure of foot specificity in the walks."""
    out = np.full(len(footholds), np.nan)
    hips = footholds[["plan_hip_x", "plan_hip_y", "plan_hip_z"]].to_numpy(float)
    for r, (row, hip) in enumerate(zip(footholds.itertuples(index=False), hips, strict=True)):
        patch = terrain_patch(field, hip, resolution=oracle.resolution)
        offset = (row.touchdown_x - hip[0], row.touchdown_y - hip[1])
        out[r] = cell_measures(oracle, patch, row.leg, foot, [offset])[0][0]
    return out
