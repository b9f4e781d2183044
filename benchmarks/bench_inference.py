"""Benchmark: network inference for one 40 x 40 map (1,600 candidates) on this CPU.

Prints the median batch-1 latency of the eager model and of the frozen TorchScript model
(``replicate.model.optimise_for_inference``: BatchNorm folded into the convolutions), both under
``torch.inference_mode``, at 1 and 2 threads; the throughput at batch 64; the largest output
difference between the two (must be <= 1e-4); and the network of the CNN planner's default path,
the exported graph under ONNX Runtime at one thread (``replicate.planner.OnnxPlanner``, issue
#29), timed in the same rounds as the frozen model at one thread (its fallback), with its largest
probability gap to eager (<= 1e-5). The target is judged on that one fixed configuration, the
one the CNN planner runs by default (not the best of all). Target: the paper's onboard latency
for one map of 1,600 candidates at batch 1 (``replicate.paper.LATENCY_MS``, Sec. VII-C).

    python benchmarks/bench_inference.py [--repeats 50]
"""

from __future__ import annotations

from _common import interleaved_medians  # first: sets one BLAS thread before NumPy loads

# isort: split
import argparse
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from replicate.export import export_onnx
from replicate.model import FootholdNet, optimise_for_inference
from replicate.paper import LATENCY_MS
from replicate.planner import CnnPlanner, OnnxPlanner
from replicate.rebalance import merge_levels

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
    for threads in (1, 2):
        torch.set_num_threads(threads)
        e1, f1 = median_ms(eager, x, f, args.repeats), median_ms(fast, x, f, args.repeats)
        e64 = median_ms(eager, xb, fb, max(3, args.repeats // 10))
        f64 = median_ms(fast, xb, fb, max(3, args.repeats // 10))
        print(
            f"{threads} thread(s): batch 1 eager {e1:.2f} ms, frozen {f1:.2f} ms "
            f"(ratio {e1 / f1:.2f}x); batch 64 eager {64e3 / e64:.0f} maps/s, "
            f"frozen {64e3 / f64:.0f} maps/s"
        )
    print(f"largest |frozen - eager| output difference: {diff:.2e} (<= 1e-4 required)")
    torch.set_num_threads(1)
    table = merge_levels(np.ones(256), 17)
    with tempfile.TemporaryDirectory() as tmp:
        ort = OnnxPlanner(export_onnx(CnnPlanner(eager, table, eager=eager), Path(tmp) / "n.onnx"))
    xn, fn = x.numpy(), f.numpy()
    with torch.inference_mode():
        gap = float(np.abs(ort.probabilities(xn, fn) - torch.softmax(eager(x, f), 1).numpy()).max())

        def frozen() -> None:
            fast(x, f)

        medians = interleaved_medians(
            {"ort": lambda: ort.probabilities(xn, fn), "frozen": frozen}, args.repeats
        )
    default, fallback = medians["ort"] * 1e3, medians["frozen"] * 1e3
    print(
        f"ONNX Runtime, 1 thread, batch 1: {default:.2f} ms; the frozen model, 1 thread, in the "
        f"same rounds: {fallback:.2f} ms ({fallback / default:.2f}x); largest |p - p_eager|: "
        f"{gap:.1e} (<= 1e-5 required)"
    )
    print(
        f"planner configuration (default: ONNX Runtime, 1 thread), batch 1: {default:.2f} ms; "
        f"target <= {TARGET_MS} ms: {'met' if default <= TARGET_MS else 'NOT met'} "
        f"(paper: {TARGET_MS} ms onboard)"
    )


if __name__ == "__main__":
    main()
