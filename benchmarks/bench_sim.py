"""Real-time factor of the PyBullet simulation in DIRECT mode (target >= 5x, issue 7).

For each foot: standing on the 1 cm platform heightfield (physics, springs and 250 Hz control
only), and a 0.5 m walk on flat ground with the baseline planner (everything: mapping, planning,
IK, logging). Reference measured in the same run: the same robot standing on a plain
``GEOM_PLANE``, which isolates the heightfield's contact cost.
"""

# isort: split
import _common  # noqa: F401  (one BLAS thread, before NumPy)

# isort: split
import time

import numpy as np
import pybullet as pb

from replicate.kinematics import LEGS, standing_pose
from replicate.sim.feet import FEET
from replicate.sim.robot import Robot
from replicate.sim.walk import SOLVER_ITERATIONS, TIME_STEP, WalkConfig, run_walk
from replicate.sim.world import load_terrain, platform

STAND_SECONDS = 3.0


def stand_rtf(foot: str, plane: bool) -> float:
    client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -9.81, physicsClientId=client)
        pb.setTimeStep(TIME_STEP, physicsClientId=client)
        pb.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS, physicsClientId=client)
        if plane:
            shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
            pb.createMultiBody(0, shape, physicsClientId=client)
        else:
            load_terrain(client, platform(0))
        robot = Robot(client, foot, [0.0, 0.0, 0.545])
        q = np.array([standing_pose(leg) for leg in LEGS])
        robot.reset_joints(q)
        n = int(STAND_SECONDS / TIME_STEP)
        t0 = time.perf_counter()
        for k in range(n):
            if k % 4 == 0:
                robot.command(q)
            robot.apply_springs()
            pb.stepSimulation(physicsClientId=client)
        return STAND_SECONDS / (time.perf_counter() - t0)
    finally:
        pb.disconnect(client)


def main() -> None:
    print(f"time step {TIME_STEP * 1e3:.0f} ms, {SOLVER_ITERATIONS} solver iterations, DIRECT")
    for foot in FEET:
        hf = np.median([stand_rtf(foot, plane=False) for _ in range(3)])
        plane = np.median([stand_rtf(foot, plane=True) for _ in range(3)])
        walk = run_walk(
            WalkConfig(terrain="flat", foot=foot, planner="baseline", distance=0.5, seed=0)
        )
        met = "met" if walk.real_time_factor >= 5 else "NOT met"
        print(
            f"{foot:>5}: standing on the platform {hf:5.2f}x real time (plane reference "
            f"{plane:5.2f}x); walking {walk.real_time_factor:5.2f}x (target >= 5x: {met})"
        )


if __name__ == "__main__":
    main()
