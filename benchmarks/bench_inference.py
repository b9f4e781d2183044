"""Benchmark: network inference for one 40 x 40 map (1,600 candidates) on this CPU.

Prints the median batch-1 latency of the eager model and of the frozen TorchScript model
(``replicate.model.optimise_for_inference``: BatchNorm folded into the convolutions), both under
``torch.inference_mode``, at 1 and 2 threads; the throughput at batch 64; and the largest output
difference between the two (must be <= 1e-4). The target is judged on one fixed configuration,
the one the CNN planner runs: the frozen model at 2 threads (not the best of all four). Target:
the paper's onboard latency for one map of 1,600 candidates at batch 1
(``replicate.paper.LATENCY_MS``, Sec. VII-C).

    python benchmarks/bench_inference.py [--repeats 50]
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import torch

from replicate.model import FootholdNet, optimise_for_inference
from replicate.paper import LATENCY_MS

TARGET_MS = LATENCY_MS["cnn_per_map"]  # Sec. VII-C, onboard


def median_ms(net, x, f, repeats: int) -> float:
    with torch.inference_mode():
        for _ in range(5):
            net(x, f)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            net(x, f)
            times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    warnings.filterwarnings("ignore", category=UserWarning)
    torch.manual_seed(0)
    eager = FootholdNet().eval()
    fast = optimise_for_inference(eager)
    x, f = torch.randn(1, 1, 40, 40) * 0.05 - 0.5, torch.tensor([[2.4, 0.0]])
    xb, fb = torch.randn(64, 1, 40, 40) * 0.05 - 0.5, torch.randn(64, 2)
    with torch.inference_mode():
        diff = max(
            float((fast(x, f) - eager(x, f)).abs().max()),
            float((fast(xb, fb) - eager(xb, fb)).abs().max()),
        )
    planner_config = None
    for threads in (1, 2):
        torch.set_num_threads(threads)
        e1, f1 = median_ms(eager, x, f, args.repeats), median_ms(fast, x, f, args.repeats)
        e64 = median_ms(eager, xb, fb, max(3, args.repeats // 10))
        f64 = median_ms(fast, xb, fb, max(3, args.repeats // 10))
        if threads == 2:
            planner_config = f1
        print(
            f"{threads} thread(s): batch 1 eager {e1:.2f} ms, frozen {f1:.2f} ms "
            f"(ratio {e1 / f1:.2f}x); batch 64 eager {64e3 / e64:.0f} maps/s, "
            f"frozen {64e3 / f64:.0f} maps/s"
        )
    print(f"largest |frozen - eager| output difference: {diff:.2e} (<= 1e-4 required)")
    print(
        f"planner configuration (frozen, 2 threads), batch 1: {planner_config:.2f} ms; target <= "
        f"{TARGET_MS} ms: {'met' if planner_config <= TARGET_MS else 'NOT met'} "
        f"(paper: {TARGET_MS} ms onboard)"
    )


if __name__ == "__main__":
    main()
