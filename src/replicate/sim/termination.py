"""The stuck rule of a walk (less than :data:`~replicate.sim.walk_config.STUCK_PROGRESS` of
progress over :data:`~replicate.sim.walk_config.STUCK_STEPS` steps) and what a stall is put down
to."""

from __future__ import annotations

from collections.abc import Sequence

from replicate.sim.walk_config import STUCK_PROGRESS, STUCK_STEPS

__all__ = [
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
