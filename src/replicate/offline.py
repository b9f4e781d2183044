"""Offline comparison of the planners on held-out patches (paper Sec. V, Fig. 9, Sec. VII-C).

For each planner and foot, on the same patches: the analytic contact cost ``J_e`` (eq. 6, with the
dataset's normalisers) at the chosen foothold, its distance from the nominal foothold, how often
the choice is kinematically infeasible (``J_K`` infinite there: outside the workspace, a collision,
under the body) or no feasible cell was found; and each planner's median latency per map.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Mapping, Sequence

import numpy as np

from replicate.cost import CostNormalisers, terrain_cost
from replicate.foot import FootShape
from replicate.kinematics import kinematic_cost


def offline_comparison(
    planners: Mapping[str, object],
    patches: np.ndarray,
    feet: Mapping[str, FootShape],
    nominal: tuple[int, int],
    normalisers: CostNormalisers,
    resolution: float = 0.02,
) -> tuple[list[dict[str, float | str]], dict[tuple[str, str], list[tuple[int, int]]]]:
    """Per planner and foot: mean and median ``J_e`` at the choice, mean distance from the
    nominal [m], infeasible-choice and no-foothold shares. Also returns every choice's index."""
    rows, choices = [], {}
    j_k = [kinematic_cost(p, "LF", resolution) for p in patches]
    for foot_name, foot in feet.items():
        j_e = [terrain_cost(p, foot, resolution, normalisers=normalisers) for p in patches]
        for planner_name, planner in planners.items():
            picked, costs, dists, infeasible, none = [], [], [], 0, 0
            for k, patch in enumerate(patches):
                choice = planner.plan(patch, nominal, foot, "LF")
                picked.append(choice.index)
                none += not choice.feasible
                if not np.isfinite(j_k[k][choice.index]):
                    infeasible += 1
                    continue
                costs.append(j_e[k][choice.index])
                dists.append(np.hypot(*np.subtract(choice.index, nominal)) * resolution)
            choices[(planner_name, foot_name)] = picked
            n = len(patches)
            rows.append(
                {
                    "planner": planner_name,
                    "foot": foot_name,
                    "J_e_mean": float(np.mean(costs)) if costs else float("nan"),
                    "J_e_median": float(np.median(costs)) if costs else float("nan"),
                    "distance_m_mean": float(np.mean(dists)) if dists else float("nan"),
                    "infeasible_share": infeasible / n,
                    "no_foothold_share": none / n,
                    "patches": n,
                }
            )
    return rows, choices


def planner_latency(
    planner: object,
    elevation: np.ndarray,
    nominal: tuple[int, int],
    foot: FootShape,
    repeats: int = 30,
) -> float:
    """Median wall time of one ``plan`` on one map [ms] (after three warm-up calls)."""
    for _ in range(3):
        planner.plan(elevation, nominal, foot)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        planner.plan(elevation, nominal, foot)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def latency_table(
    planners: Mapping[str, object],
    patches: Sequence[np.ndarray],
    nominal: tuple[int, int],
    foot: FootShape,
    repeats: int = 30,
) -> dict[str, float]:
    """Median latency per map [ms] of each planner, over the first few patches."""
    return {
        name: statistics.median(planner_latency(p, m, nominal, foot, repeats) for m in patches[:3])
        for name, p in planners.items()
    }
