"""Benchmark: foothold planning latency per planner, one 40 x 40 map and a batch of four (the
legs of a gait cycle), issues #17 and #29 (paper Sec. VII-C), offline and inside a walk.

Medians of whole ``plan`` / ``plan_many`` calls (inputs' checks, mirroring, network or exact
cost, eq. 9 on the class index, smoothing, distance term, argmin) on example patches, every
planner timed in the same rounds, one call each in turn (``_common.interleaved_medians``: on a
shared machine the load falls on all alike; the two-thread levers in rounds of their own with
the default, since a second thread spins on after each call), with the references measured in
the same run:

- CNN planner: the package's default (``CnnPlanner.from_checkpoint``: ONNX Runtime on
  ``best.onnx``, one thread), the frozen TorchScript graph with one thread (its fallback, and the
  reference for the speed: the default before #29) and with PyTorch's two, the eager network
  with one thread (the reference for the outputs) and two, the frozen graph in channels_last,
  oneDNN fusion (``torch.jit.optimize_for_inference``), ONNX Runtime with two threads, and on an
  int8 graph (static quantisation, QDQ, calibrated on 32 patches). Each with its largest
  probability gap to eager.
- Oracle: the code before the second pass of #17 (``_reference.ReferenceOracle``) and the
  package's, the same cost maps and choices; the ratio of their medians, one map and four.
- Baseline: the package's (unchanged by #17) and the per-candidate reference.
- Inside a walk (``--walk-distance`` m of the platform with ball feet, 0 to skip), each planner
  but the eager network: the walk's per-step parts (``map_ms``: ray casts and patch;
  ``planning_ms``: the plan; ``network_ms``: the CNN's network within it, the rest being eq. 9's
  cost and eq. 1's selection), then the same planner offline on the walk's own maps, right after
  it: hot (the median of five calls per map) and after a 64 MB sweep of the caches before each
  call, as the physics between two plans leaves them.

Targets: CNN <= the paper's onboard latency (``replicate.paper.LATENCY_MS``, 8.5 ms), oracle and
baseline <= 2 ms, a walk's planning step within 1.5 ms of the offline figure. The CNN uses
``data/<profile>/model/best.pt`` when it exists, else an untrained network of the same shape
(the same work), saved as a checkpoint so that the default is built as for a trained one.

    python benchmarks/bench_planners.py [--profile default] [--repeats 50] [--walk-distance 0.5]
"""

from __future__ import annotations

from _common import (
    interleaved_medians,
    median_seconds,
)  # first: sets one BLAS thread before NumPy loads

# isort: split
import argparse
import logging
import os
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from _reference import ReferenceOracle

from replicate.checkpoint import CHECKPOINT_FORMAT, save_checkpoint
from replicate.cpu import cpu_model
from replicate.evaluate import nominal_cell
from replicate.export import OUTPUT_TOLERANCE, export_onnx
from replicate.foot import BALL, SOFT
from replicate.maps import grid
from replicate.model import FootholdNet, optimise_for_inference
from replicate.paper import LATENCY_MS
from replicate.paths import data_dir
from replicate.planner import BaselinePlanner, CnnPlanner, OnnxPlanner, OraclePlanner
from replicate.rebalance import merge_levels
from replicate.terrain import example_patch

#: CNN: the paper's onboard latency (Sec. VII-C); oracle and baseline: our own targets.
TARGETS_MS = {"cnn": LATENCY_MS["cnn_per_map"], "oracle": 2.0, "baseline": 2.0}
#: The walk's planning step may exceed the offline figure by this much (issue #29).
WALK_EXCESS_MS = 1.5
LEGS = ("LF", "RF", "LH", "RH")
DEFAULT = "cnn default: ONNX Runtime, 1 thr"
TORCHSCRIPT = "cnn frozen TorchScript, 1 thread"
EAGER = "cnn eager (reference), 1 thread"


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


def _checkpoint(profile: str, tmp: Path) -> tuple[Path, str]:
    """The profile's ``best.pt``, else an untrained network of the default shape saved in
    ``tmp``; with its description."""
    best = data_dir(profile) / "model" / "best.pt"
    if best.exists():
        return best, str(best)
    torch.manual_seed(0)
    eager = FootholdNet().eval()
    payload = {
        "format": CHECKPOINT_FORMAT,
        "model_config": eager.config_dict(),
        "model_state": eager.state_dict(),
        "class_table": merge_levels(np.ones(256), 17).as_dict(),
    }
    return save_checkpoint(tmp / "best.pt", payload), "an untrained network"


class _Recorder:
    """A planner that keeps a copy of every map a walk asks it to plan, and what the walk reads
    of it (its ``network_ms``, ``resolution``)."""

    def __init__(self, planner: Any) -> None:
        self.planner, self.calls = planner, []

    def plan(self, elevation, nominal, foot, leg="LF"):
        self.calls.append((elevation.copy(), nominal, leg))
        return self.planner.plan(elevation, nominal, foot, leg)

    def __getattr__(self, name: str) -> Any:
        if name == "planner":  # not set yet (copy, pickle)
            raise AttributeError(name)
        return getattr(self.planner, name)

    def __deepcopy__(self, memo: dict) -> _Recorder:  # a walk's config deep-copies its planner
        return self


def _in_walk(
    planner: Any, checkpoint: Path | None, distance: float, patch: np.ndarray
) -> dict[str, float]:
    """One short platform walk (ball feet) with ``planner``: the medians of its per-step parts
    [ms] and its first plan; then, in the same process right after it, the planner offline on
    each of the walk's own maps (hot: the median of five calls), on the example ``patch`` in turn
    with them (hot), and on its own map once more after a sweep of the caches."""
    from replicate.sim import walk

    recorder = _Recorder(planner)
    config = walk.WalkConfig(
        terrain="platform", foot="ball", planner=recorder, checkpoint=checkpoint, distance=distance
    )
    previous = torch.get_num_threads()
    torch.set_num_threads(1)  # as the platform runs' workers (replicate.sim.experiment)
    try:
        result = walk.run_walk(config)
    finally:
        torch.set_num_threads(previous)
    summary, footholds = result.summary(), result.footholds
    nominal = nominal_cell(patch.shape)
    own, example, swept = [], [], []
    sweep = np.ones(64 * 2**20 // 8)
    for elevation, cell, leg in recorder.calls:
        medians = interleaved_medians(
            {
                "own": lambda e=elevation, c=cell, leg=leg: planner.plan(e, c, BALL, leg),
                "example": lambda: planner.plan(patch, nominal, BALL),
            },
            5,
            warmup=1,
        )
        own.append(medians["own"] * 1e3)
        example.append(medians["example"] * 1e3)
        sweep += 1.0  # 64 MB written: the caches hold none of the planner's data now
        t0 = time.perf_counter()
        planner.plan(elevation, cell, BALL, leg)
        swept.append((time.perf_counter() - t0) * 1e3)
    networked = summary["network_ms_median"] is not None
    return {
        "steps": len(result.planning_ms),
        "map_ms": summary["map_ms_median"],
        "planning_ms": summary["planning_ms_median"],
        "network_ms": summary["network_ms_median"] if networked else float("nan"),
        "rest_ms": float(np.median(footholds["planning_ms"] - footholds["network_ms"]))
        if networked
        else float("nan"),
        "first_ms": result.planning_ms[0],
        "own_ms": float(np.median(own)),
        "example_ms": float(np.median(example)),
        "swept_ms": float(np.median(swept)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="default")
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--walk-distance", type=float, default=0.5)
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    logging.disable(logging.WARNING)  # the quantiser's notes
    tmp = Path(tempfile.mkdtemp())
    best, source = _checkpoint(args.profile, tmp)
    cnn = CnnPlanner.from_checkpoint(best)  # the package's default
    if best.parent == tmp:
        oracle, reference_oracle, walk_checkpoint = OraclePlanner(), ReferenceOracle(), None
    else:
        oracle, reference_oracle = (
            OraclePlanner.from_checkpoint(best),
            ReferenceOracle.from_checkpoint(best),
        )
        walk_checkpoint = best
    rng = np.random.default_rng(0)
    patches = [example_patch(rng, hip_height=h).astype(np.float64) for h in (0.44, 0.5, 0.54, 0.56)]
    patch, nominal = patches[2], nominal_cell(patches[2].shape)
    nominals = [nominal] * 4
    print(
        f"CPU: {cpu_model()} ({os.cpu_count()} cores; load average {os.getloadavg()[0]:.1f} at the "
        f"start: other processes share them); network: {source}; BLAS 1 thread; example "
        "patches, hips 0.44-0.56 m"
    )
    print(f"default CNN planner: {type(cnn).__name__}, backend {cnn.backend}")

    eager_net = cnn.eager
    kw = {"height_range": cnn.height_range, "smoothing": cnn.smoothing}
    torch.set_num_threads(2)  # PyTorch's global setting; a planner's ``threads`` overrides it
    levers: dict[str, CnnPlanner] = {
        DEFAULT: cnn,
        TORCHSCRIPT: CnnPlanner(_frozen(eager_net), cnn.table, threads=1, **kw),
        "cnn frozen TorchScript, 2 thr": CnnPlanner(
            _frozen(eager_net), cnn.table, threads=None, **kw
        ),
        EAGER: CnnPlanner(eager_net, cnn.table, threads=1, **kw),
        "cnn eager, 2 thr": CnnPlanner(eager_net, cnn.table, threads=2, **kw),
        "cnn frozen + channels_last, 1 thr": CnnPlanner(
            _frozen(eager_net, channels_last=True), cnn.table, threads=1, **kw
        ),
        "cnn frozen + oneDNN fusion, 1 thr": CnnPlanner(
            _frozen(eager_net, onednn=True), cnn.table, threads=1, **kw
        ),
    }
    path = export_onnx(CnnPlanner(eager_net, cnn.table, eager=eager_net, **kw), tmp / "b.onnx")
    levers["cnn ONNX Runtime, 2 thr"] = OnnxPlanner(path, 2)
    calibration = np.stack([example_patch(rng, hip_height=0.5) for _ in range(32)])
    levers["cnn ONNX Runtime int8, 1 thread"] = OnnxPlanner(
        _int8(path, calibration, tmp / "b.int8.onnx"), 1
    )
    others = {
        "oracle, before #17's pass (reference)": reference_oracle,
        "oracle": oracle,
        "baseline": BaselinePlanner(),
    }
    every = levers | others

    x = np.stack(patches)[:, None].astype(np.float32)
    f = np.array([[SOFT.cp, SOFT.cr]] * 4, dtype=np.float32)
    reference_p = levers[EAGER].probabilities(x, f)
    gaps = {
        name: float(np.abs(p.probabilities(x, f) - reference_p).max()) for name, p in levers.items()
    }
    # Two groups of rounds: a two-thread lever's idle thread spins on after its call and would
    # slow whichever planner comes next, so those are timed apart, with the default beside them.
    two = [name for name in every if "2 thr" in name]
    groups = [[n for n in every if n not in two], [DEFAULT, *two]]
    one_by, four_by = [], []
    for group in groups:
        one_by.append(
            interleaved_medians(
                {n: lambda p=every[n]: p.plan(patch, nominal, SOFT) for n in group}, args.repeats
            )
        )
        four_by.append(
            interleaved_medians(
                {n: lambda p=every[n]: p.plan_many(patches, nominals, SOFT, LEGS) for n in group},
                args.repeats,
            )
        )
    one, four = one_by[1] | one_by[0], four_by[1] | four_by[0]  # the default of the first group
    print(f"{'planner':>38}  {'1 map [ms]':>10}  {'4 maps [ms]':>11}  max |p - p_eager|")
    for name in every:
        gap = f"  {gaps[name]:.1e}" if name in gaps else ""
        print(f"{name:>38}  {one[name] * 1e3:10.2f}  {four[name] * 1e3:11.2f}{gap}")
    print(
        f"{'':>38}  the default, timed beside the two-thread levers: {one_by[1][DEFAULT] * 1e3:.2f}"
        f" / {four_by[1][DEFAULT] * 1e3:.2f} ms"
    )
    same = all(
        np.array_equal(oracle.cost_map(p, SOFT), reference_oracle.cost_map(p, SOFT))
        and oracle.plan(p, nominal, SOFT, leg).index
        == reference_oracle.plan(p, nominal, SOFT, leg).index
        for p in patches
        for leg in LEGS
    )
    print(f"{'':>38}  oracle: the same cost maps and choices as before #17's pass: {same}")
    before = "oracle, before #17's pass (reference)"
    print(
        f"{'':>38}  oracle speed-up: {one[before] / one['oracle']:.2f}x (1 map), "
        f"{four[before] / four['oracle']:.2f}x (4)"
    )
    print(
        f"{'':>38}  default CNN vs TorchScript (same run): "
        f"{one[TORCHSCRIPT] / one[DEFAULT]:.2f}x faster (1 map), "
        f"{four[TORCHSCRIPT] / four[DEFAULT]:.2f}x (4)"
    )

    # the fastest whose outputs stay within OUTPUT_TOLERANCE of eager (the int8 graph does not)
    fastest = min((one[k], k) for k, gap in gaps.items() if gap <= OUTPUT_TOLERANCE)
    for name, value in (
        (f"cnn (package default: {cnn.backend}, 1 thread)", one[DEFAULT]),
        ("cnn (TorchScript fallback, 1 thread)", one[TORCHSCRIPT]),
        (f"cnn (fastest within {OUTPUT_TOLERANCE:.0e}: {fastest[1]})", fastest[0]),
        ("oracle", one["oracle"]),
        ("baseline", one["baseline"]),
    ):
        target = TARGETS_MS[name.split()[0]]
        verdict = "met" if value * 1e3 <= target else "NOT met"
        print(f"target {name}: {value * 1e3:.2f} ms per map (<= {target} ms: {verdict})")

    if args.walk_distance > 0:
        print(
            f"\nin a walk ({args.walk_distance} m of the platform, ball feet, 1 thread), medians "
            "[ms] per step: map = ray casts and patch, plan = planning_ms, network within it, "
            "eq. 9 + selection = plan - network; then offline in the same process right after "
            "the walk: on its own maps, on the example patch in turn with them, on its own maps "
            "after a 64 MB cache sweep; excess = plan - the example patch's"
        )
        print(
            f"{'planner':>38}  {'steps':>5}  {'map':>5}  {'plan':>6}  {'network':>7}  "
            f"{'eq.9+sel':>8}  {'1st plan':>8}  {'own maps':>8}  {'example':>7}  {'swept':>6}  "
            f"{'excess':>6}"
        )
        for name in (DEFAULT, TORCHSCRIPT, "oracle", "baseline"):
            w = _in_walk(every[name], walk_checkpoint, args.walk_distance, patch)
            excess = w["planning_ms"] - w["example_ms"]
            verdict = "met" if excess <= WALK_EXCESS_MS else "NOT met"
            print(
                f"{name:>38}  {w['steps']:5d}  {w['map_ms']:5.2f}  {w['planning_ms']:6.2f}  "
                f"{w['network_ms']:7.2f}  {w['rest_ms']:8.2f}  {w['first_ms']:8.1f}  "
                f"{w['own_ms']:8.2f}  {w['example_ms']:7.2f}  {w['swept_ms']:6.2f}  "
                f"{excess:+6.2f} ({verdict})"
            )
        print(f"{'':>38}  target: excess <= {WALK_EXCESS_MS} ms")

    i, j = np.indices(patch.shape)
    cells = np.argwhere(np.hypot(i - nominal[0], j - nominal[1]) * 0.02 <= 0.175)
    loop = median_seconds(lambda: per_candidate_scores(patch, cells), 3)
    interior = np.all((cells >= 3) & (cells < np.array(patch.shape) - 3), axis=1)
    vectorised = BaselinePlanner().traversability(patch)["score"][tuple(cells[interior].T)]
    gap = float(np.abs(per_candidate_scores(patch, cells[interior]) - vectorised).max())
    print(
        f"baseline per candidate: {loop / len(cells) * 1e3:.3f} ms per candidate "
        f"({len(cells)} candidates, {loop / one['baseline']:.1f}x the vectorised map); "
        f"largest |per-candidate - vectorised| score: {gap:.1e} (interior cells)"
    )
    low, high = LATENCY_MS["baseline_per_candidate"]
    print(
        f"paper: CNN {LATENCY_MS['cnn_per_map']} ms per map onboard; "
        f"baseline {low}-{high} ms per candidate; load average at the end "
        f"{os.getloadavg()[0]:.1f}"
    )


if __name__ == "__main__":
    main()
