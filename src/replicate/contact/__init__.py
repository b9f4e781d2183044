"""The grip bench (issue 41): how far a foothold holds a loaded foot, in PyBullet and MuJoCo.

:func:`grip_margin` loads one foot on one candidate cell of an elevation patch and measures the
horizontal force (as a multiple of the load) at which its sole slides 1 cm and the moment at
which it tips 5 deg (:mod:`replicate.contact.bench`); the foot is a walk foot (the walk's own
models) or a rigid sole of the cost model's shape (:mod:`replicate.contact.rig`). The protocol is
engine neutral; :mod:`replicate.contact.pybullet_engine` and :mod:`replicate.contact.mujoco_engine`
hold everything engine specific.
"""

from replicate.contact.bench import (
    DIRECTIONS,
    ENGINES,
    RAMP,
    SLIDE_CAP,
    SLIDE_DISTANCE,
    STANCE_LOAD_N,
    TERRAIN_RESOLUTION,
    TIP_ANGLE,
    TIP_CAP,
    GripResult,
    Ramp,
    grip_margin,
    grip_margins,
)

__all__ = [
    "DIRECTIONS",
    "ENGINES",
    "RAMP",
    "SLIDE_CAP",
    "SLIDE_DISTANCE",
    "STANCE_LOAD_N",
    "TERRAIN_RESOLUTION",
    "TIP_ANGLE",
    "TIP_CAP",
    "GripResult",
    "Ramp",
    "grip_margin",
    "grip_margins",
]
