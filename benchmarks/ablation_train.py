"""Ablation of the training choices at an equal budget of optimiser steps (issue: labels and
training). Trains each variant of the ``default`` profile's training on the same dataset for the
same number of steps (one thread each, two at a time) and prints the test metrics of each on the
same test patches (eq. 13's RMSE, accuracy, feasible-cell RMSE, infeasible recall).

    python benchmarks/ablation_train.py [--steps 600] [--patches 200] [--out /tmp/ablation]

Needs ``data/default/dataset`` with its ``classes.json`` (notebooks 02 and 03). Variants: the
profile as is; the expected squared class-distance term (lambda 0.01); dropout 0.1; a constant
learning rate instead of warm-up + cosine; batches of 32 single-foot rows (no grouping); 16
patches with 4 of their feet each.
"""

from __future__ import annotations

from replicate.environ import set_one_thread

set_one_thread()

# isort: split
import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from dataclasses import asdict, replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

VARIANTS = {
    "profile": {},
    "distance term 0.01": {"distance_loss": 0.01},
    "dropout 0.1": {"dropout": 0.1},
    "constant lr": {"lr_schedule": "constant", "warmup_steps": 0},
    "rows of 32, one foot": {"patches_per_batch": 32, "feet_per_patch": 1},
    "16 patches x 4 feet": {"patches_per_batch": 16, "feet_per_patch": 4},
    "32 patches x 2 feet": {"patches_per_batch": 32, "feet_per_patch": 2},
    "rows of 32 + distance 0.01": {
        "patches_per_batch": 32,
        "feet_per_patch": 1,
        "distance_loss": 0.01,
    },
}


def run(name: str, overrides: dict, steps: int, patches: int, out: str) -> dict:
    import torch

    from replicate.checkpoint import load_checkpoint, model_from_checkpoint
    from replicate.evaluate import confusion_matrix, metrics_from_confusion, predict_grouped
    from replicate.paths import dataset_dir
    from replicate.rebalance import read_classes
    from replicate.shards import Dataset
    from replicate.train import PatchBatches, TrainConfig, train

    torch.set_num_threads(1)
    profile = TrainConfig.from_profile("default")
    budget = {
        "train_steps": steps,
        "validation_every": max(steps // 2, 1),
        "warmup_steps": min(profile.warmup_steps, steps // 10),
        "train_minutes": 0.0,
    }
    config = replace(profile, **{**budget, **overrides})
    folder = Path(out) / name.replace(" ", "_").replace(",", "")
    t0 = time.perf_counter()
    best = train(dataset_dir("default"), folder, config, resume=True, progress=False)
    seconds = time.perf_counter() - t0
    model = model_from_checkpoint(load_checkpoint(best))
    data = Dataset(dataset_dir("default"))
    table, _ = read_classes(dataset_dir("default"), data.metadata["config_key"])
    test = PatchBatches(data, "test", table)
    ids = np.arange(min(patches, len(test)))
    rows = test.groups[ids]
    inputs, feet, labels = data.gather(rows.ravel())
    pred = predict_grouped(model, inputs[:: rows.shape[1]], feet[: rows.shape[1]])  # (F, P, ..)
    true = table.to_classes(labels).reshape(len(ids), rows.shape[1], *labels.shape[1:])
    cm = confusion_matrix(np.swapaxes(true, 0, 1), pred, table.n_classes)
    return {"variant": name, "seconds": seconds, **asdict(metrics_from_confusion(cm))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--patches", type=int, default=200)
    parser.add_argument("--out", default="/tmp/ablation")
    parser.add_argument("--only", nargs="*", default=None)
    args = parser.parse_args()
    names = args.only or list(VARIANTS)
    with ProcessPoolExecutor(2) as pool:
        futures = [
            pool.submit(run, n, VARIANTS[n], args.steps, args.patches, args.out) for n in names
        ]
        results = [f.result() for f in futures]
    print(
        f"equal budget: {args.steps} steps; test metrics on {args.patches} test patches x 13 feet"
    )
    keys = (
        "rmse",
        "accuracy",
        "feasible_rmse",
        "feasible_accuracy",
        "infeasible_recall",
        "infeasible_as_cheap",
        "seconds",
    )
    print("| variant | " + " | ".join(keys) + " |")
    print("|" + " --- |" * (len(keys) + 1))
    for r in results:
        print(f"| {r['variant']} | " + " | ".join(f"{r[k]:.3f}" for k in keys) + " |")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "ablation.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
