"""PyBullet platform runs (paper Sec. VI): ANYmal C walks a terrain with a foot and a planner.

- :mod:`.world`: heightfields (the seeded platform, flat ground, user arrays) and loading them;
- :mod:`.feet`: URDF variants with ball, flat and soft feet, generated at run time;
- :mod:`.robot`: the robot in PyBullet (joint impedance with feed-forward, sole springs, contacts);
- :mod:`.mapping`: the ray-cast elevation map;
- :mod:`.gait`: the static crawl's geometry (order, nominals, support, base pose, swing spline);
- :mod:`.metrics`: roll/pitch over distance, summaries with 95 % intervals;
- :mod:`.density`: how often a crawl's nominal footholds meet a terrain feature (oracle cost);
- :mod:`.walk`: :func:`run_walk` with :class:`WalkConfig` -> :class:`WalkResult`.
"""

from replicate.environ import quiet_stdout

with quiet_stdout(stderr=True):  # PyBullet prints its build time on import
    import pybullet  # noqa: F401

from replicate.sim.walk import PLANNERS, WalkConfig, WalkResult, run_walk
from replicate.sim.world import Heightfield, as_heightfield, platform

__all__ = [
    "PLANNERS",
    "Heightfield",
    "WalkConfig",
    "WalkResult",
    "as_heightfield",
    "platform",
    "run_walk",
]
