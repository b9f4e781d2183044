"""Benchmark: foothold planning latency per planner, one 40 x 40 map and a batch of four (the
legs of a gait cycle), issue #17 (paper Sec. VII-C).

Medians of whole ``plan`` / ``plan_many`` calls (inputs' checks, mirroring, network or exact
cost, smoothing, distance term, argmin) on example patches, with today's implementation measured
in the same run as the reference:

- CNN planner, side by side: the eager network (the reference for the outputs) with one and two
  intra-op threads, the frozen TorchScript graph (``optimise_for_inference``) with PyTorch's two
  threads (today's planner, the reference for the speed) and with one (the package's default now,
  ``CnnPlanner(threads=1)``), the frozen graph in channels_last, oneDNN fusion
  (``torch.jit.optimize_for_inference``), ONNX Runtime (``replicate.export.OnnxPlanner``, the
  optional extra ``onnx``) with one and two threads, and ONNX Runtime on an int8 graph (static
  quantisation, QDQ, calibrated on 32 patches). Each with its largest probability gap to eager.
- Oracle: today's J_K (``_reference.ReferenceOracle``: the code before the second pass of #17)
  and the package's, the same cost maps and choices; the ratio of their medians, one map and
  four.
- Baseline: the package's (unchanged by #17, so today's too) and the per-candidate reference.

Targets: CNN <= the paper's onboard latency (``replicate.paper.LATENCY_MS``, 8.5 ms), oracle and
baseline <= 2 ms. The CNN uses ``data/<profile>/model/best.pt`` when it exists, else an untrained
network of the same shape (the same work).

    python benchmarks/bench_planners.py [--profile default] [--repeats 50]
"""

from __future__ import annotations

from _common import median_seconds  # first: sets one BLAS thread before NumPy loads

# isort: split
import argparse
import logging
import platform
import tempfile
import warnings
from pathlib import Path

import numpy as np
import torch
from _reference import ReferenceOracle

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
LEGS = ("LF", "RF", "LH", "RH")
#: A CNN variant counts as the same planner when its probabilities stay this close to eager's.
OUTPUT_TOLERANCE = 1e-5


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


def _frozen(eager: torch.nn.Module, channels_last: bool = False, onednn: bool = False):
    """The frozen TorchScript graph, optionally in channels_last and/or with oneDNN fusion."""
    if not channels_last and not onednn:
        return optimise_for_inference(eager)
    model = eager
    example = (torch.zeros(1, 1, 40, 40), torch.zeros(1, 2))
    if channels_last:
        import copy

        model = copy.deepcopy(eager).to(memory_format=torch.channels_last).eval()
    with torch.no_grad():
        graph = torch.jit.freeze(torch.jit.trace(model, example, check_trace=False))
        if onednn:
            graph = torch.jit.optimize_for_inference(graph)
        for _ in range(3):
            graph(*example)
    return graph


def _int8(onnx_path: Path, patches: np.ndarray, out: Path) -> Path:
    """Static int8 quantisation (QDQ, per channel) of the exported graph, calibrated on patches."""
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quantize_static,
    )

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            feet = np.random.default_rng(1).uniform(-2.4, 2.4, (len(patches), 2))
            self.rows = iter(
                {"elevation": p[None, None].astype(np.float32), "foot": f[None].astype(np.float32)}
                for p, f in zip(patches, feet, strict=True)
            )

        def get_next(self):
            return next(self.rows, None)

    quantize_static(
        str(onnx_path),
        str(out),
        Reader(),
        quant_format=QuantFormat.QDQ,
        per_channel=True,
        activation_type=QuantType.QUInt8,
        weight_type=QuantType.QInt8,
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="default")
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    logging.disable(logging.WARNING)  # the quantiser's notes
    best = data_dir(args.profile) / "model" / "best.pt"
    if best.exists():
        cnn = CnnPlanner.from_checkpoint(best)
        oracle, source = OraclePlanner.from_checkpoint(best), str(best)
        reference_oracle = ReferenceOracle.from_checkpoint(best)
    else:
        torch.manual_seed(0)
        eager = FootholdNet().eval()
        table = merge_levels(np.ones(256), 17)
        cnn = CnnPlanner(optimise_for_inference(eager), table, eager=eager)
        oracle, reference_oracle = OraclePlanner(), ReferenceOracle()
        source = "an untrained network"
    rng = np.random.default_rng(0)
    patches = [example_patch(rng, hip_height=h).astype(np.float64) for h in (0.44, 0.5, 0.54, 0.56)]
    patch, nominal = patches[2], nominal_cell(patches[2].shape)
    nominals = [nominal] * 4
    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        )
    except (OSError, StopIteration):
        pass
    print(f"CPU: {cpu}; network: {source}; BLAS 1 thread; example patches, hips 0.44-0.56 m")

    eager_net = cnn.eager
    kw = {"height_range": cnn.height_range, "smoothing": cnn.smoothing}
    torch.set_num_threads(2)  # PyTorch's global setting; a planner's ``threads`` overrides it
    levers: dict[str, CnnPlanner] = {
        "cnn eager (reference), 1 thread": CnnPlanner(eager_net, cnn.table, threads=1, **kw),
        "cnn eager, 2 threads": CnnPlanner(eager_net, cnn.table, threads=2, **kw),
        "cnn frozen TorchScript, 2 thr (today)": CnnPlanner(
            _frozen(eager_net), cnn.table, threads=None, **kw
        ),
        "cnn frozen TorchScript, 1 thread": CnnPlanner(
            _frozen(eager_net), cnn.table, threads=1, **kw
        ),
        "cnn frozen + channels_last, 1 thr": CnnPlanner(
            _frozen(eager_net, channels_last=True), cnn.table, threads=1, **kw
        ),
        "cnn frozen + oneDNN fusion, 1 thr": CnnPlanner(
            _frozen(eager_net, onednn=True), cnn.table, threads=1, **kw
        ),
    }
    tmp = Path(tempfile.mkdtemp())
    try:
        from replicate.export import OnnxPlanner, export_onnx

        exported = CnnPlanner(eager_net, cnn.table, eager=eager_net, **kw)
        path = export_onnx(exported, tmp / "b.onnx")
        for threads in (1, 2):
            levers[f"cnn ONNX Runtime, {threads} thread(s)"] = OnnxPlanner(path, threads)
        calibration = np.stack([example_patch(rng, hip_height=0.5) for _ in range(32)])
        int8 = _int8(path, calibration, tmp / "b.int8.onnx")
        levers["cnn ONNX Runtime int8, 1 thread"] = OnnxPlanner(int8, 1)
    except ImportError as err:
        print(f"(ONNX levers left out: {err})")

    x = np.stack(patches)[:, None].astype(np.float32)
    f = np.array([[SOFT.cp, SOFT.cr]] * 4, dtype=np.float32)
    reference_p = levers["cnn eager (reference), 1 thread"].probabilities(x, f)
    results: dict[str, tuple[float, float]] = {}
    gaps: dict[str, float] = {}
    print(f"{'planner':>36}  {'1 map [ms]':>10}  {'4 maps [ms]':>11}  max |p - p_eager|")
    for name, planner in levers.items():
        gap = float(np.abs(planner.probabilities(x, f) - reference_p).max())
        for _ in range(3):
            planner.plan(patch, nominal, SOFT)
            planner.plan_many(patches, nominals, SOFT, LEGS)
        one = median_seconds(lambda p=planner: p.plan(patch, nominal, SOFT), args.repeats)
        four = median_seconds(
            lambda p=planner: p.plan_many(patches, nominals, SOFT, LEGS), args.repeats
        )
        results[name], gaps[name] = (one, four), gap
        print(f"{name:>36}  {one * 1e3:10.2f}  {four * 1e3:11.2f}  {gap:.1e}")

    others = {
        "oracle, today's J_K (reference)": reference_oracle,
        "oracle": oracle,
        "baseline (today's, unchanged)": BaselinePlanner(),
    }
    for name, planner in others.items():
        for _ in range(3):
            planner.plan(patch, nominal, SOFT)
        one = median_seconds(lambda p=planner: p.plan(patch, nominal, SOFT), args.repeats)
        four = median_seconds(
            lambda p=planner: p.plan_many(patches, nominals, SOFT, LEGS), args.repeats
        )
        results[name] = (one, four)
        print(f"{name:>36}  {one * 1e3:10.2f}  {four * 1e3:11.2f}")
    same = all(
        np.array_equal(oracle.cost_map(p, SOFT), reference_oracle.cost_map(p, SOFT))
        and oracle.plan(p, nominal, SOFT, leg).index
        == reference_oracle.plan(p, nominal, SOFT, leg).index
        for p in patches
        for leg in LEGS
    )
    print(f"{'':>36}  oracle: the same cost maps and choices as today's: {same}")
    today = results["oracle, today's J_K (reference)"]
    ratios = [t / n for t, n in zip(today, results["oracle"], strict=True)]
    print(f"{'':>36}  oracle speed-up vs today's: {ratios[0]:.2f}x (1 map), {ratios[1]:.2f}x (4)")

    default = results["cnn frozen TorchScript, 1 thread"][0] * 1e3
    # the fastest whose outputs stay within OUTPUT_TOLERANCE of eager (the int8 graph does not)
    fastest = min((results[k][0], k) for k, gap in gaps.items() if gap <= OUTPUT_TOLERANCE)
    for name, value in (
        ("cnn (package default: frozen TorchScript, 1 thread)", default),
        (f"cnn (fastest: {fastest[1]})", fastest[0] * 1e3),
        ("oracle", results["oracle"][0] * 1e3),
        ("baseline", results["baseline (today's, unchanged)"][0] * 1e3),
    ):
        target = TARGETS_MS[name.split()[0]]
        verdict = "met" if value <= target else "NOT met"
        print(f"target {name}: {value:.2f} ms per map (<= {target} ms: {verdict})")

    baseline = "baseline (today's, unchanged)"
    i, j = np.indices(patch.shape)
    cells = np.argwhere(np.hypot(i - nominal[0], j - nominal[1]) * 0.02 <= 0.175)
    loop = median_seconds(lambda: per_candidate_scores(patch, cells), 3)
    interior = np.all((cells >= 3) & (cells < np.array(patch.shape) - 3), axis=1)
    vectorised = BaselinePlanner().traversability(patch)["score"][tuple(cells[interior].T)]
    gap = float(np.abs(per_candidate_scores(patch, cells[interior]) - vectorised).max())
    print(
        f"baseline per candidate: {loop / len(cells) * 1e3:.3f} ms per candidate "
        f"({len(cells)} candidates, {loop / results[baseline][0]:.1f}x the vectorised map); "
        f"largest |per-candidate - vectorised| score: {gap:.1e} (interior cells)"
    )
    low, high = LATENCY_MS["baseline_per_candidate"]
    print(
        f"paper: CNN {LATENCY_MS['cnn_per_map']} ms per map onboard; "
        f"baseline {low}-{high} ms per candidate"
    )


if __name__ == "__main__":
    main()
