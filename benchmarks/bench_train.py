"""Benchmark: training throughput (rows per second) of one optimiser step on this CPU.

Measures, in the same run and on the same data, the step the rewrite replaced (32 single-foot
rows, NCHW, float32) against patch-grouped batches (8 patches x 13 feet, the encoder once per
patch) with each lever added (channels_last, bf16 autocast where the CPU has native bf16), and
the ``default`` profile's step (32 patches x 1 foot, channels_last, bf16 if native: the layout
that learned most per second in ``benchmarks/ablation_train.py``). Target: the grouped step
>= 2x the replaced step's rows per second.

Then the levers of steps per second on the ``default`` step (issue: the network at the
feasibility border): one thread against two, and ``torch.compile`` (inductor, the first calls
compile and are not timed) against eager, each as ms per step and the ratio to eager on one
thread, measured in the same run. A lever is adopted only when it pays on both CPUs of the
machine kind; the budget stays a number of steps.

    python benchmarks/bench_train.py [--dataset data/default/dataset] [--steps 6] [--threads 2]
                                     [--no-compile]

Without a dataset it synthesizes a small one (smoke-sized) in a temporary folder.
"""

from __future__ import annotations

from _common import median_seconds  # first: sets one BLAS thread before NumPy loads

# isort: split
import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from replicate.model import FootholdNet
from replicate.rebalance import read_classes, rebalance_dataset
from replicate.shards import Dataset
from replicate.train import PatchBatches, TrainConfig, native_bf16, train_step

TARGET = 2.0


def _dataset(path: str | None, tmp: Path) -> Path:
    if path and Path(path, "classes.json").is_file():
        return Path(path)
    from replicate.dataset import DatasetConfig, synthesize

    config = DatasetConfig.from_profile("smoke", dataset_patches=80, shard_patches=40)
    out = synthesize(config, tmp / "dataset", workers=1, progress=False)
    rebalance_dataset(out, 17)
    return out


def rows_per_second(
    batches, weights, config: TrainConfig, steps: int, compiled: bool = False
) -> float:
    torch.manual_seed(0)
    model = FootholdNet(num_classes=len(weights), dropout=config.dropout)
    if config.channels_last:
        model = model.to(memory_format=torch.channels_last)
    if compiled:  # train_step calls model.forward_grouped: compile that bound method
        model.forward_grouped = torch.compile(model.forward_grouped)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3)
    feet = min(config.feet_per_patch, batches.feet)
    state = {"step": 0}

    def step() -> None:
        k = state["step"]
        state["step"] += 1
        ids = np.arange(k * config.patches_per_batch, (k + 1) * config.patches_per_batch)
        ids %= len(batches)
        columns = batches.step_feet(0, 0, k, len(ids), feet)
        batch = batches.batch(ids, columns, torch.device("cpu"))
        train_step(model, batch, optimizer, weights, config, torch.device("cpu"))

    for _ in range(3 if compiled else 2):
        step()  # warm-up: oneDNN picks its kernels (and inductor compiles) on the first calls
    return config.patches_per_batch * feet / median_seconds(step, steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", default="data/default/dataset")
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--no-compile", action="store_true", help="skip torch.compile")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        folder = _dataset(args.dataset, Path(tmp))
        data = Dataset(folder)
        table, weights = read_classes(folder, data.metadata["config_key"])
        batches = PatchBatches(data, "train", table)
        weights = torch.tensor(weights, dtype=torch.float32)
        profile = TrainConfig.from_profile("default")
        old = replace(
            profile, patches_per_batch=32, feet_per_patch=1, channels_last=False, train_bf16=False
        )
        grouped = replace(profile, patches_per_batch=8, feet_per_patch=13)
        variants = {
            "replaced: 32 x 1, NCHW, float32": old,
            "grouped 8 x 13, NCHW, float32": replace(
                grouped, channels_last=False, train_bf16=False
            ),
            "grouped 8 x 13, channels_last, float32": replace(grouped, train_bf16=False),
            "grouped 8 x 13, channels_last, bf16 if native": grouped,
            "default 32 x 1, channels_last, float32": replace(profile, train_bf16=False),
            "default 32 x 1, channels_last, bf16 if native": profile,
        }
        rates = {
            name: (rows_per_second(batches, weights, c, args.steps), c)
            for name, c in variants.items()
        }
        levers = {}
        for threads in (1, 2):
            torch.set_num_threads(threads)
            for compiled in (False, True)[: 1 if args.no_compile else 2]:
                name = f"default, {threads} thread{'s' * (threads > 1)}, " + (
                    "torch.compile" if compiled else "eager"
                )
                try:
                    levers[name] = rows_per_second(batches, weights, profile, args.steps, compiled)
                except Exception as err:  # inductor needs a C++ compiler; say why it is out
                    print(f"{name}: not measured ({type(err).__name__}: {err})")
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} threads; native bf16: {native_bf16()}")
    reference = rates["replaced: 32 x 1, NCHW, float32"][0]
    for name, (rate, config) in rates.items():
        feet = min(config.feet_per_patch, 13)
        print(
            f"{name:>46}: {rate:6.1f} rows/s, {rate / feet:6.1f} patches/s, "
            f"{1e3 * config.patches_per_batch * feet / rate:5.0f} ms/step ({rate / reference:.2f}x)"
        )
    ratio = rates["grouped 8 x 13, channels_last, bf16 if native"][0] / reference
    verdict = "met" if ratio >= TARGET else "NOT met"
    print(f"grouped / replaced rows per second: {ratio:.2f}x (target >= {TARGET}x: {verdict})")
    print(f"levers of the default step ({profile.patches_per_batch} x {profile.feet_per_patch}):")
    base = levers.get("default, 1 thread, eager")
    for name, rate in levers.items():
        ms = 1e3 * profile.patches_per_batch * profile.feet_per_patch / rate
        print(f"{name:>46}: {ms:5.0f} ms/step ({rate / base:.2f}x eager on 1 thread)")


if __name__ == "__main__":
    main()
