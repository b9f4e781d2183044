"""Benchmark: the analytic terrain cost J_e (eq. 6) of one 40 x 40 map, on one thread.

Prints the median time of ``terrain_cost`` for one map (1,600 candidates), the median of a
per-cell ``numpy.linalg.lstsq`` loop computing the same cost in the same run, their ratio, and
the peak memory of one call. Target: <= 0.5 ms per map. For scale, the paper's CNN and baseline
latencies (``replicate.paper.LATENCY_MS``, Sec. VII-C).

    python benchmarks/bench_cost.py [--repeats 300]
"""

from __future__ import annotations

from _common import median_seconds  # first: sets one BLAS thread before NumPy loads

# isort: split
import argparse
import os
import platform
import tracemalloc

import numpy as np

from replicate.cost import terrain_cost
from replicate.foot import BALL
from replicate.paper import LATENCY_MS
from replicate.terrain import example_patch

TARGET_MS = 0.5


def lstsq_loop(elevation: np.ndarray, resolution: float = 0.02) -> np.ndarray:
    """Reference: one lstsq per cell on the edge-padded map, then eq. 6 with the defaults."""
    (bx, ax), (by, ay) = BALL.footprint_window(resolution)
    nx, ny = BALL.footprint_cells(resolution)
    x, y = BALL.footprint_offsets(resolution)
    gx, gy = np.meshgrid(x, y, indexing="ij")
    a = np.stack([np.ones(nx * ny), gx.ravel(), gx.ravel() ** 2, gy.ravel(), gy.ravel() ** 2], 1)
    padded = np.pad(elevation.astype(np.float64), ((bx, ax), (by, ay)), mode="edge")
    cost = np.empty(elevation.shape)
    for i in range(elevation.shape[0]):
        for j in range(elevation.shape[1]):
            h = padded[i : i + nx, j : j + ny].ravel()
            c, *_ = np.linalg.lstsq(a, h, rcond=None)
            j_f = np.abs(h - a @ c).sum()
            slopes = 0.25 / 2.0 * (abs(c[1]) + abs(c[3]))
            curvatures = 0.25 / 4.8 * (abs(BALL.cp - c[2]) + abs(BALL.cr - c[4]))
            cost[i, j] = 2.0 * j_f + slopes + curvatures
    return cost


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=300)
    args = parser.parse_args()
    elevation = example_patch(np.random.default_rng(0))
    np.testing.assert_allclose(terrain_cost(elevation, BALL), lstsq_loop(elevation), rtol=1e-8)

    for _ in range(20):  # warm-up
        terrain_cost(elevation, BALL)
    ours = median_seconds(lambda: terrain_cost(elevation, BALL), args.repeats)
    reference = median_seconds(lambda: lstsq_loop(elevation), max(3, args.repeats // 100))
    tracemalloc.start()
    terrain_cost(elevation, BALL)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    world = np.zeros((600, 600), dtype=np.float32)
    world_s = median_seconds(lambda: terrain_cost(world, BALL), 5)

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; 1 thread; np {np.__version__}")
    print(
        f"terrain_cost, 40 x 40 map (1,600 candidates): median {ours * 1e3:.3f} ms "
        f"({ours / 1600 * 1e6:.3f} us per candidate), peak memory {peak / 1024:.0f} KiB"
    )
    print(f"per-cell lstsq loop, same map:               median {reference * 1e3:.1f} ms")
    print(f"ratio (lstsq loop / terrain_cost):           {reference / ours:.0f}x")
    print(f"terrain_cost, 600 x 600 world map:           median {world_s * 1e3:.1f} ms")
    verdict = "met" if ours * 1e3 <= TARGET_MS else "NOT met"
    print(f"target <= {TARGET_MS} ms per map: {verdict}")
    low, high = LATENCY_MS["baseline_per_candidate"]
    print(
        f"paper, for scale: CNN {LATENCY_MS['cnn_per_map']} ms per 1,600 candidates; "
        f"baseline {low}-{high} ms per candidate"
    )


if __name__ == "__main__":
    main()
