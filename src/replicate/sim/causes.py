"""Why a walk stopped early: the events a walk records while it runs, and the cause of a fall or
a stall read from the steps before it (issue 37).

A walk (:mod:`replicate.sim.walk`) records an :class:`Event` whenever one of these happens:

- ``reach``: a leg's target has no IK solution (outside the leg's workspace or joint limits);
- ``support``: during a swing, the whole robot's centre of mass (PyBullet's) lies outside the
  support triangle of the three stance soles (less than :data:`SUPPORT_LIMIT` inside it);
- ``slip``: a foot in its loaded stance has slid more than :data:`SLIP_LIMIT` from where it
  carried its full load;
- ``collision``: a swing touched the terrain before its descent (or with its shank), or the body
  or a thigh touched the ground.

:func:`stop_cause` names a fall's or a stall's cause: the earliest event in the window of the
last :data:`WINDOW_STEPS` steps before the stop (ties in time by the order of :data:`CAUSES`),
else what the stop itself says (a body on the ground or swing collisions: ``collision``; a
nominal foothold pushed off the map: ``reach``), else ``other``. A walk that reached its
distance has no cause (``""``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "CAUSES",
    "SLIP_LIMIT",
    "SUPPORT_LIMIT",
    "WINDOW_STEPS",
    "Event",
    "stop_cause",
    "stop_detail",
    "triangle_margin",
]

#: The causes a fall or a stall is put down to, in the order that breaks ties.
CAUSES = ("reach", "support", "slip", "collision", "other")
#: [m] a loaded foot sliding farther than this from where it was loaded is a ``slip`` event.
SLIP_LIMIT = 0.02
#: [m] a centre of mass less than this inside the stance triangle is a ``support`` event: the
#: triangle itself, not shrunk. The gait aims the centre of mass at the border of the triangle
#: shrunk by 0.04 m (:data:`replicate.sim.gait.SUPPORT_MARGIN`) and reaches it within a few
#: centimetres: on platform walks that crossed (AMD EPYC, 30 walks at alpha_d 35) the swing's
#: smallest margin has a median of 3 cm and a lower quartile of 2.0-3.0 cm, so any shrunk
#: triangle would flag ordinary steps (docs/deviations.md).
SUPPORT_LIMIT = 0.0
#: Steps before the stop whose events can name its cause (the stopping step and the one before).
WINDOW_STEPS = 2


@dataclass(frozen=True)
class Event:
    """Something that can make a walk fall or stall: when [s], which :data:`CAUSES` entry, and a
    detail for people (the leg, the phase, a distance)."""

    t: float
    cause: str
    detail: str = ""

    def __post_init__(self) -> None:
        if self.cause not in CAUSES[:-1]:
            raise ValueError(f"unknown event cause {self.cause!r}; events are {CAUSES[:-1]}")


def stop_cause(stop_reason: str, events: Sequence[Event], window_start: float) -> str:
    """The cause (one of :data:`CAUSES`) of a walk that stopped with ``stop_reason``: ``""``
    unless it fell or got stuck; else the earliest of ``events`` at or after ``window_start``
    [s] (the start of the window of steps before the stop), ties by :data:`CAUSES`' order; else
    the cause the stop itself names; else ``"other"``."""
    if not (stop_reason.startswith("fell") or stop_reason.startswith("stuck")):
        return ""
    recent = [e for e in events if e.t >= window_start]
    if recent:
        first = min(recent, key=lambda e: (e.t, CAUSES.index(e.cause)))
        return first.cause
    if "body on the ground" in stop_reason or "swing collisions" in stop_reason:
        return "collision"
    if "outside the map" in stop_reason:
        return "reach"
    return "other"


def stop_detail(events: Sequence[Event], window_start: float, cause: str) -> str:
    """The first event of ``cause`` in the window, in words (``""``: none)."""
    for event in events:
        if event.t >= window_start and event.cause == cause:
            return f"{event.cause} at {event.t:.2f} s: {event.detail}"
    return ""


def triangle_margin(point: np.ndarray, triangle: np.ndarray) -> float:
    """Signed distance [m] of a 2-D ``point`` inside the triangle ``(3, 2)``: the distance to
    its nearest edge line, positive inside, negative outside (the smallest of the three edges'
    signed distances)."""
    p = np.asarray(triangle, dtype=float)
    q = np.asarray(point, dtype=float)
    area2 = (p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0])
    if abs(area2) < 1e-12:
        return -float(np.min(np.linalg.norm(p - q, axis=1)))
    orientation = np.sign(area2)
    a, b = p, np.roll(p, -1, axis=0)
    edge = b - a
    cross = edge[:, 0] * (q[1] - a[:, 1]) - edge[:, 1] * (q[0] - a[:, 0])
    return float(np.min(orientation * cross / np.linalg.norm(edge, axis=1)))
