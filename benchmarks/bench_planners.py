"""Benchmark: one foothold plan on one 40 x 40 map, batch 1, for each planner (Sec. VII-C).

Prints the median latency of the CNN planner (frozen network), the oracle (exact J_K + J_e) and the
point-contact baseline on the example patch, with references measured in the same run: the CNN
planner on the eager network, and the baseline's score computed one candidate at a time
(smoothing, PCA normal, score per cell, as a per-candidate planner does) over the cells of its
search disc. Targets: CNN <= the paper's onboard latency (``replicate.paper.LATENCY_MS``), oracle
<= 2 ms, baseline <= 2 ms. The CNN planner uses ``data/<profile>/model/best.pt`` when it exists,
else an untrained network of the same shape.

    python benchmarks/bench_planners.py [--profile default] [--repeats 50]
"""

from __future__ import annotations

from _common import median_seconds  # first: sets one BLAS thread before NumPy loads

# isort: split
import argparse
import warnings

import numpy as np
import torch

from replicate.evaluate import nominal_cell
from replicate.foot import SOFT
from replicate.maps import grid
from replicate.model import FootholdNet, optimise_for_inference
from replicate.paper import LATENCY_MS
from replicate.paths import data_dir
from replicate.planner import BaselinePlanner, CnnPlanner, OraclePlanner
from replicate.rebalance import merge_levels
from replicate.terrain import example_patch

#: CNN: the paper's onboard latency (Sec. VII-C); oracle and baseline: our own targets.
TARGETS_MS = {"cnn": LATENCY_MS["cnn_per_map"], "oracle": 2.0, "baseline": 2.0}


def per_candidate_scores(elevation: np.ndarray, cells: np.ndarray, res: float = 0.02) -> np.ndarray:
    """Reference: the baseline's score computed separately for each candidate cell."""
    x, y = grid(elevation.shape, res)
    x, y = x[:, 0], y[0]
    out = np.empty(len(cells))
    for k, (i, j) in enumerate(cells):
        near = [
            (a, b)
            for a in range(max(i - 3, 0), min(i + 4, elevation.shape[0]))
            for b in range(max(j - 3, 0), min(j + 4, elevation.shape[1]))
        ]
        smooth = np.mean([elevation[a, b] for a, b in near if (a - i) ** 2 + (b - j) ** 2 <= 9])
        pts = np.array(
            [[x[a], y[b], elevation[a, b]] for a, b in near if (a - i) ** 2 + (b - j) ** 2 <= 6.25]
        )
        normal = np.linalg.eigh(np.cov(pts.T, bias=True))[1][:, 0]
        slope = np.arccos(min(abs(normal[2]), 1.0))
        rough = abs(elevation[i, j] - smooth)
        out[k] = max(0.5 * (1 - slope / 0.6) + 0.5 * (1 - rough / 0.1), 0.0)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="default")
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    warnings.filterwarnings("ignore", category=UserWarning)
    torch.set_num_threads(2)  # the network's intra-op threads (NumPy's BLAS stays at one)
    best = data_dir(args.profile) / "model" / "best.pt"
    if best.exists():
        cnn, oracle, source = (
            CnnPlanner.from_checkpoint(best),
            OraclePlanner.from_checkpoint(best),
            str(best),
        )
    else:
        torch.manual_seed(0)
        eager = FootholdNet().eval()
        table = merge_levels(np.ones(256), 17)
        cnn = CnnPlanner(optimise_for_inference(eager), table, eager=eager)
        oracle, source = OraclePlanner(), "an untrained network"
    patch = example_patch(np.random.default_rng(0), hip_height=0.54).astype(np.float64)
    nominal = nominal_cell(patch.shape)
    planners = {
        "cnn": cnn,
        "cnn (eager, reference)": CnnPlanner(cnn.eager, cnn.table),
        "oracle": oracle,
        "baseline": BaselinePlanner(),
    }
    print(f"network: {source}; torch 2 threads, BLAS 1; the example patch, hip at 0.54 m")
    timings = {}
    for name, planner in planners.items():
        for _ in range(3):
            planner.plan(patch, nominal, SOFT)
        timings[name] = median_seconds(lambda p=planner: p.plan(patch, nominal, SOFT), args.repeats)
        target = TARGETS_MS.get(name)
        verdict = ""
        if target is not None:
            met = "met" if timings[name] * 1e3 <= target else "NOT met"
            verdict = f" (target <= {target} ms: {met})"
        print(f"{name:>24}: median {timings[name] * 1e3:.2f} ms per map{verdict}")
    print(f"{'':>24}  frozen vs eager: {timings['cnn (eager, reference)'] / timings['cnn']:.2f}x")
    i, j = np.indices(patch.shape)
    cells = np.argwhere(np.hypot(i - nominal[0], j - nominal[1]) * 0.02 <= 0.175)
    loop = median_seconds(lambda: per_candidate_scores(patch, cells), 3)
    # Same answer: the per-candidate scores equal the vectorised map's where every neighbour
    # lies inside the map (the vectorised kernel treats cells beyond the border as missing).
    interior = np.all((cells >= 3) & (cells < np.array(patch.shape) - 3), axis=1)
    vectorised = BaselinePlanner().traversability(patch)["score"][tuple(cells[interior].T)]
    gap = float(np.abs(per_candidate_scores(patch, cells[interior]) - vectorised).max())
    print(
        f"{'baseline per candidate':>24}: {loop / len(cells) * 1e3:.3f} ms per candidate "
        f"({len(cells)} candidates of the search disc, {loop / timings['baseline']:.1f}x the "
        "vectorised whole map)"
    )
    print(f"{'':>24}  largest |per-candidate - vectorised| score: {gap:.1e} (interior cells)")
    low, high = LATENCY_MS["baseline_per_candidate"]
    print(
        f"paper: CNN {LATENCY_MS['cnn_per_map']} ms per map onboard; "
        f"baseline {low}-{high} ms per candidate"
    )


if __name__ == "__main__":
    main()
