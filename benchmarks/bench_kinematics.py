"""Benchmark: the kinematic term J_K of one 40 x 40 map and the closed-form IK, on one thread.

Prints, with a reference measured in the same run:

- ``kinematic_cost`` of one 40 x 40 map (the example patch at standing height, and flat ground),
  against a per-cell loop of Pinocchio's damped least-squares IK (the IK part of J_K only, so
  a lower bound of a per-cell J_K), whose reachability is checked against ours; target <= 2 ms;
- ``LegKinematics.inverse`` of 100,000 points, against Pinocchio's iterative (damped
  least-squares) IK per point on a subset;
- the workspace grid's build time (first use, then cached under ``data/cache/``).

    python benchmarks/bench_kinematics.py [--repeats 100]
"""

from __future__ import annotations

from _common import median_seconds  # first: sets one BLAS thread before NumPy loads

# isort: split
import argparse
import time

import numpy as np
import pinocchio as pin

from replicate.kinematics import kinematic_cost, leg_kinematics
from replicate.kinematics.model import robot_model
from replicate.kinematics.workspace import build_workspace, workspace_grid
from replicate.maps import grid
from replicate.terrain import example_patch

TARGET_MS = 2.0
STANDING_HIP_HEIGHT = 0.54  # [m]


def per_cell_loop(elevation: np.ndarray) -> np.ndarray:
    """Reference: the IK part of J_K one cell at a time with a per-point iterative solver
    (Pinocchio, damped least squares); returns each cell's reached position error [m]."""
    kin = leg_kinematics("LF")
    x, y = grid(elevation.shape, 0.02)
    targets = kin.hip + np.stack([x, y, elevation + kin.contact_offset], axis=-1).reshape(-1, 3)
    q = pinocchio_ik(targets)
    return np.linalg.norm(kin.forward(q) - targets, axis=1).reshape(elevation.shape)


def pinocchio_ik(points: np.ndarray, iterations: int = 100) -> np.ndarray:
    """Reference IK: Pinocchio FK and frame Jacobian, damped least squares, per point."""
    model = robot_model()
    data = model.createData()
    kin = leg_kinematics("LF")
    frame = model.getFrameId("LF_FOOT")
    cols = list(kin.q_index)
    out = np.empty((len(points), 3))
    for n, target in enumerate(points):
        q = np.zeros(model.nq)
        q[cols] = [-0.1, 0.7, -1.0]
        for _ in range(iterations):
            pin.framesForwardKinematics(model, data, q)
            err = target - data.oMf[frame].translation
            if np.linalg.norm(err) < 1e-9:
                break
            jac = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:3, cols]
            q[cols] += jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(3), err)
        out[n] = q[cols]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=100)
    args = parser.parse_args()

    t0 = time.perf_counter()
    build_workspace()
    build_s = time.perf_counter() - t0
    workspace_grid()  # cached for what follows

    patch = example_patch(np.random.default_rng(0), hip_height=STANDING_HIP_HEIGHT)
    flat = np.full((40, 40), -STANDING_HIP_HEIGHT, dtype=np.float32)
    kinematic_cost(patch)  # warm caches
    ours_patch = median_seconds(lambda: kinematic_cost(patch), args.repeats)
    ours_flat = median_seconds(lambda: kinematic_cost(flat), args.repeats)
    loop = median_seconds(lambda: per_cell_loop(patch), 1)
    # Same answer: where Pinocchio reaches a cell within joint limits, ours says reachable.
    error = per_cell_loop(patch)
    ours_reach = (
        leg_kinematics("LF")
        .inverse(
            leg_kinematics("LF").hip
            + np.stack(
                [*grid(patch.shape, 0.02), patch + leg_kinematics("LF").contact_offset], -1
            ).reshape(-1, 3)
        )[1]
        .reshape(patch.shape)
    )
    agree = float(((error < 1e-6) == ours_reach).mean())

    kin = leg_kinematics("LF")
    rng = np.random.default_rng(1)
    q = rng.uniform(kin.lower_limits, kin.upper_limits, (100_000, 3))
    points = kin.forward(q)
    ik = median_seconds(lambda: kin.inverse(points), 10)
    subset = points[:200]
    ref = median_seconds(lambda: pinocchio_ik(subset), 1) / len(subset)
    q_ref = pinocchio_ik(subset[:50])
    converged = np.linalg.norm(kin.forward(q_ref) - subset[:50], axis=1) < 1e-6

    infeasible = float(np.isinf(kinematic_cost(flat)).mean())
    print(f"workspace grid build (1 cm voxels):          {build_s:.2f} s")
    print(f"kinematic_cost, example patch 40 x 40:       median {ours_patch * 1e3:.3f} ms")
    print(f"kinematic_cost, flat ground 40 x 40:         median {ours_flat * 1e3:.3f} ms")
    print(f"per-cell Pinocchio IK loop (same patch):     {loop * 1e3:.1f} ms")
    print(
        f"reachable cells, ours vs Pinocchio (error < 1 um): {agree:.1%} agree "
        "(Pinocchio ignores joint limits, so ours may be stricter)"
    )
    print(f"ratio (loop / kinematic_cost):               {loop / ours_patch:.0f}x")
    print(
        f"target <= {TARGET_MS} ms per map: {'met' if ours_patch * 1e3 <= TARGET_MS else 'NOT met'}"
    )
    print(
        f"inverse, 100,000 points:                     median {ik * 1e3:.1f} ms "
        f"({ik / len(points) * 1e9:.0f} ns per point)"
    )
    print(
        f"Pinocchio damped least-squares IK per point: {ref * 1e6:.0f} us "
        f"(ratio {ref / (ik / len(points)):.0f}x; converged on {converged.mean():.0%}, "
        "joint limits ignored)"
    )
    print(
        f"infeasible cells on flat ground at standing height ({STANDING_HIP_HEIGHT} m): "
        f"{infeasible:.1%}"
    )


if __name__ == "__main__":
    main()
