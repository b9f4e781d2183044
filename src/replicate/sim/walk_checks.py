"""What a walk refuses before and during the run: a terrain that cuts into the robot's spawn pose
(:func:`check_spawn`, from the standing stance :func:`standing_feet` and :func:`spawn_feet`) and a
planner's answer that is not a foothold on its map (:func:`check_choice`)."""

from __future__ import annotations

import math
import operator
from typing import Any

import numpy as np

from replicate.kinematics.model import LEGS, leg_kinematics, standing_pose
from replicate.sim.feet import CONTACT_OFFSET, SOLE_LENGTH
from replicate.sim.robot import SPAWN_HEIGHT
from replicate.sim.world import Heightfield

__all__ = [
    "check_choice",
    "check_spawn",
    "spawn_feet",
    "standing_feet",
]


def standing_feet() -> np.ndarray:
    """FOOT frames ``(4, 3)`` in the base frame at the SRDF standing pose [m] (``LEGS`` order):
    the nominal stance."""
    return np.stack([leg_kinematics(leg).forward(standing_pose(leg)[None])[0] for leg in LEGS])


def spawn_feet(start: np.ndarray, ground: float) -> np.ndarray:
    """World positions ``(4, 3)`` of the soles' lowest points in the spawn pose (standing joint
    angles, heading +x, base ``SPAWN_HEIGHT`` above ``ground``) [m]."""
    local = standing_feet()
    base = np.array([start[0], start[1], ground + SPAWN_HEIGHT])
    return base + local - np.array([0.0, 0.0, CONTACT_OFFSET])


def check_spawn(field: Heightfield, start: np.ndarray) -> None:
    """``ValueError`` when the terrain cuts into the robot's spawn pose.

    The robot is spawned with its base ``SPAWN_HEIGHT`` above the terrain at ``start`` and its
    soles a few millimetres above it; nowhere under the robot (the rectangle around the four
    feet, widened by half a sole's length) may the terrain rise above the lowest sole. Otherwise
    PyBullet would start with the terrain inside a foot or the body and the walk end as a "fall".
    """
    start = np.asarray(start, dtype=float)
    ground = float(field.height_at(start[0], start[1]))
    soles = spawn_feet(start, ground)
    low = soles[:, :2].min(axis=0) - SOLE_LENGTH / 2
    high = soles[:, :2].max(axis=0) + SOLE_LENGTH / 2
    n = np.ceil((high - low) / (field.resolution / 2)).astype(int) + 1
    x, y = np.meshgrid(np.linspace(low[0], high[0], n[0]), np.linspace(low[1], high[1], n[1]))
    heights = field.height_at(x, y)
    k = np.unravel_index(np.argmax(heights), heights.shape)
    top, limit = float(heights[k]), float(soles[:, 2].min())
    if top > limit + 1e-9:
        raise ValueError(
            f"the terrain cuts into the robot's spawn pose: it rises to {top:.3f} m at (x, y) = "
            f"({x[k]:.3f}, {y[k]:.3f}) m under the robot, {top - limit:.3f} m above the spawned "
            f"soles ({limit:.3f} m: the terrain at the start ({start[0]:.3f}, {start[1]:.3f}) m, "
            f"{ground:.3f} m, + the base's spawn height {SPAWN_HEIGHT} m - the legs' standing "
            f"height); the ground under the robot's start (x in [{low[0]:.2f}, {high[0]:.2f}], "
            f"y in [{low[1]:.2f}, {high[1]:.2f}] m) must not rise above the terrain at the start "
            f"(a user array puts the start 0.7 m from its low-x edge)"
        )


def check_choice(choice: Any, elevation: np.ndarray, resolution: float, planner: Any) -> None:
    """``ValueError`` naming the planner and the problem when its answer is not a foothold on
    the map: an index outside it, a position not finite or off the map (a NaN height only on a
    missing cell, as the built-in planners' fallback gives)."""
    bad = f"the planner {type(planner).__name__} returned an invalid foothold"
    index, position = getattr(choice, "index", None), getattr(choice, "position", None)
    if index is None or position is None:
        raise ValueError(f"{bad}: {choice!r} is not a FootholdChoice (no index or position)")
    try:
        i, j = (operator.index(v) for v in index)
    except (TypeError, ValueError):
        raise ValueError(f"{bad}: index {index!r} is not a pair of integer cells") from None
    sx, sy = elevation.shape
    if not (0 <= i < sx and 0 <= j < sy):
        raise ValueError(f"{bad}: index {(i, j)} lies outside the {sx} x {sy} map")
    try:
        x, y, z = (float(v) for v in position)
    except (TypeError, ValueError):
        raise ValueError(f"{bad}: position {position!r} is not (x, y, z) in metres") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{bad}: position {position!r} is not finite")
    if not math.isfinite(z) and not (math.isnan(z) and math.isnan(elevation[i, j])):
        raise ValueError(
            f"{bad}: position {position!r} has a non-finite height on a mapped cell {(i, j)}"
        )
    half_x, half_y = sx * resolution / 2, sy * resolution / 2
    if abs(x) > half_x + 1e-9 or abs(y) > half_y + 1e-9:
        raise ValueError(
            f"{bad}: position ({x:.3f}, {y:.3f}) m lies outside the map (|x| <= {half_x:.3f}, "
            f"|y| <= {half_y:.3f} m around the hip)"
        )
