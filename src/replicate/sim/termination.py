"""How a walk ends other than by arriving: the fall rule (:func:`fall_reason`: a non-finite
state, |roll| or |pitch| beyond :data:`~replicate.sim.walk_config.FALL_TILT`, the base within
:data:`~replicate.sim.walk_config.FALL_HEIGHT` of the terrain, a body on the ground) and the stuck
rule (less than :data:`~replicate.sim.walk_config.STUCK_PROGRESS` of progress over
:data:`~replicate.sim.walk_config.STUCK_STEPS` steps), with what a stall is put down to."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from replicate.sim.walk_config import FALL_HEIGHT, FALL_TILT, STUCK_PROGRESS, STUCK_STEPS

__all__ = [
    "fall_reason",
    "stall_cause",
    "stall_reason",
]


def stall_cause(collided: Sequence[bool]) -> str:
    """What a stall is put down to: swing collisions when at least half of the last
    ``STUCK_STEPS`` swings (``collided``) hit something before their descent, else the
    planner's footholds."""
    hits = int(sum(collided[-STUCK_STEPS:]))
    if 2 * hits >= STUCK_STEPS:
        return f"swing collisions in {hits} of the last {STUCK_STEPS} swings"
    return "the planner's footholds"


def stall_reason(progress: Sequence[float], collided: Sequence[bool]) -> str | None:
    """The stuck rule: less than ``STUCK_PROGRESS`` of base progress [m] over the last
    ``STUCK_STEPS`` steps (``progress``: the base's travel after each step) is a stall, put down
    to :func:`stall_cause`; ``None``: no stall."""
    if len(progress) <= STUCK_STEPS or progress[-1] - progress[-1 - STUCK_STEPS] >= STUCK_PROGRESS:
        return None
    return f"stuck: less than {STUCK_PROGRESS} m in {STUCK_STEPS} steps ({stall_cause(collided)})"


def fall_reason(
    position: np.ndarray,
    rpy: np.ndarray,
    check_ground: bool,
    ground: Callable[[float, float], float],
    body_on_ground: Callable[[], bool],
) -> str | None:
    """Why the base at ``position`` [m] with ``rpy`` [rad] has fallen, or None: a non-finite
    state, then the tilt; on a ``check_ground`` tick also the base's height above
    ``ground(x, y)`` and then ``body_on_ground()`` (a contact query, asked last)."""
    if not (np.isfinite(position).all() and np.isfinite(rpy).all()):
        return "fell: non-finite state"
    if abs(rpy[0]) > FALL_TILT or abs(rpy[1]) > FALL_TILT:
        return "fell: tilt"
    if check_ground:
        if position[2] - float(ground(position[0], position[1])) < FALL_HEIGHT:
            return "fell: base low"
        if body_on_ground():
            return "fell: body on the ground"
    return None
