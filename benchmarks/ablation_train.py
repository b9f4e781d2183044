"""Ablation of the training choices (issues: labels and training; the network at the
feasibility border). Trains each variant of the ``default`` profile's training from scratch, with
several seeds, and scores every run on the whole test split (all its patches x 13 feet) and the
whole unseen-feet split, with the planners' view offline beside it.

    python benchmarks/ablation_train.py --budget short [--seeds 0 1] [--only NAME ...]
    python benchmarks/ablation_train.py --budget full  [--seeds 0 1] [--only NAME ...]
                                        [--workers 2] [--out data/ablation]

``short`` (:data:`VARIANTS`): 600 optimiser steps each, the batch layouts and loss options of
the first ablation. ``full`` (:data:`LEVERS`): the ``default`` profile's budget (3,500 steps),
the levers of the feasibility border: eq. 12's class weights against equal ones, the distance
term's weight (0.01 against 0.05), a BatchNorm recalibration pass after training (the ``default``
runs' ``best.pt``, population statistics over 200 training batches:
:func:`replicate.train.recalibrate_batchnorm`), and the kinematic margin's ramp
(``margin_scale`` 2 cm against 4 and 8 cm: a label change, so those runs train and score on a
dataset of their own, built under ``--out``; their RMSE is on their own labels).

Per run (``<out>/<budget>/<variant>/seed_<k>/``: the training's folder and ``metrics.json``,
reused when present, so an interrupted ablation resumes): eq. 13's RMSE and the class metrics of
the test split, the border's share of its squared error, the worst trained foot's RMSE (test
split) and the worst unseen foot's (unseen split), and, for the ball, flat and soft feet on the
profile's ``regret_patches`` test patches, the mean foothold regret of the CNN's choice (classes,
alpha_d 35/m) and the share of choices within 3 cm of the workspace border (the CNN's and the
labels' own). Writes ``ablation_train.md`` (both budgets, every variant's mean over its seeds and
the seeds' range) and ``ablation_train.json`` into ``--out``. One thread per run.

    python benchmarks/ablation_train.py --publish [--out data/ablation]

trains nothing: it writes the full-budget runs found under ``--out`` to the committed
``figures/default/ablation_train_full.json`` and their table into
``figures/default/ablation_train.md`` between :data:`PUBLISHED_BLOCK`'s markers
(``tests/test_repository.py`` checks that the two agree).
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

from replicate.cpu import cpu_model  # noqa: E402

SHORT_STEPS = 600
_BASE = {"distance_loss": 0.0, "dropout": 0.0, "lr_schedule": "cosine"}

#: short budget: name -> (run folder, overrides of the default profile's training); every variant
#: states its batch and loss in full, so that the table does not change meaning when the
#: profile does.
VARIANTS = {
    "8 patches x 13 feet": ("profile", {"patches_per_batch": 8, "feet_per_patch": 13}),
    "8 x 13 + distance term 0.01": (
        "distance_term_0.01",
        {"patches_per_batch": 8, "feet_per_patch": 13, "distance_loss": 0.01},
    ),
    "8 x 13 + dropout 0.1": (
        "dropout_0.1",
        {"patches_per_batch": 8, "feet_per_patch": 13, "dropout": 0.1},
    ),
    "8 x 13, constant lr": (
        "constant_lr",
        {
            "patches_per_batch": 8,
            "feet_per_patch": 13,
            "lr_schedule": "constant",
            "warmup_steps": 0,
        },
    ),
    "16 patches x 4 feet": ("16_patches_x_4_feet", {"patches_per_batch": 16, "feet_per_patch": 4}),
    "32 patches x 2 feet": ("32_patches_x_2_feet", {"patches_per_batch": 32, "feet_per_patch": 2}),
    "32 patches x 1 foot": ("rows_of_32_one_foot", {"patches_per_batch": 32, "feet_per_patch": 1}),
    "32 x 1 + distance term 0.01 (default)": (
        "rows_of_32_+_distance_0.01",
        {"patches_per_batch": 32, "feet_per_patch": 1, "distance_loss": 0.01},
    ),
    "32 x 1 + distance term 0.05": (
        "rows_of_32_+_distance_0.05",
        {"patches_per_batch": 32, "feet_per_patch": 1, "distance_loss": 0.05},
    ),
    "32 x 1 + distance term 0.2": (
        "rows_of_32_+_distance_0.2",
        {"patches_per_batch": 32, "feet_per_patch": 1, "distance_loss": 0.2},
    ),
    "32 x 1 + distance term 0.01, learning rate x 2": (
        "rows_of_32_+_distance_0.01_lr_x2",
        {
            "patches_per_batch": 32,
            "feet_per_patch": 1,
            "distance_loss": 0.01,
            "learning_rate": 2e-3,
        },
    ),
}

#: full budget: name -> (run folder, {"train": overrides of the default profile's training,
#: "dataset": overrides of its dataset (a label change), "recalibrate": BatchNorm passes after
#: training (0: none), "from": the folder whose trained runs are recalibrated instead of
#: training anew}). Every lever is measured against the profile as it was before issue 27
#: adopted the distance term at 0.05 (:data:`FULL_BASE`), so the committed runs stay reproducible.
FULL_BASE = {"distance_loss": 0.01}
DEFAULT_LEVER = "default: eq. 12 weights, distance 0.01, margin ramp 2 cm"
LEVERS = {
    DEFAULT_LEVER: ("default", {}),
    "equal class weights": ("equal_class_weights", {"train": {"class_weighting": "equal"}}),
    "distance term 0.05": ("distance_0.05", {"train": {"distance_loss": 0.05}}),
    "default + BatchNorm recalibration (200 batches)": (
        "default_bn_recalibrated",
        {"recalibrate": 200, "from": "default"},
    ),
    "margin ramp 4 cm": ("margin_4cm", {"dataset": {"margin_scale": 0.04}}),
    "margin ramp 8 cm": ("margin_8cm", {"dataset": {"margin_scale": 0.08}}),
}

#: the columns of the tables: metrics.json key -> header
COLUMNS = {
    "rmse": "rmse",
    "accuracy": "accuracy",
    "feasible_rmse": "feasible_rmse",
    "infeasible_recall": "infeasible_recall",
    "infeasible_as_cheap": "infeasible_as_cheap",
    "border_error_share": "border share",
    "worst_trained_rmse": "worst trained foot",
    "unseen_rmse": "unseen rmse",
    "worst_unseen_rmse": "worst unseen foot",
    "regret_mean": "regret [classes]",
    "cnn_near_border": "CNN within 3 cm",
    "labels_near_border": "labels within 3 cm",
}


def dataset_for(overrides: dict, out: Path) -> Path:
    """The ``default`` dataset, or one with ``overrides`` of its config built under ``out``
    (with its class table: Algorithm 1 and eq. 12 as notebook 03)."""
    from replicate.dataset import DatasetConfig, synthesize
    from replicate.paths import dataset_dir
    from replicate.profiles import get_profile
    from replicate.rebalance import rebalance_dataset

    if not overrides:
        return dataset_dir("default")
    name = "_".join(f"{k}_{v}" for k, v in sorted(overrides.items()))
    folder = out / "datasets" / name
    profile = get_profile("default")
    config = DatasetConfig.from_profile(profile, **overrides)
    synthesize(config, folder, workers=profile.dataset_workers, progress=True)
    if not (folder / "classes.json").is_file():
        rebalance_dataset(folder, profile.n_classes, profile.class_weight_c)
    return folder


def _split_metrics(model, data, table, split: str) -> tuple[dict, float]:
    """Class metrics of a whole split (every patch with all its feet) and its worst foot's
    RMSE."""
    from replicate.evaluate import confusion_matrix, metrics_from_confusion, predict_grouped
    from replicate.train import PatchBatches

    batches = PatchBatches(data, split, table)
    total = np.zeros((table.n_classes, table.n_classes), dtype=np.int64)
    per_foot = np.zeros((batches.feet, table.n_classes, table.n_classes), dtype=np.int64)
    for start in range(0, len(batches), 100):
        groups = batches.groups[start : start + 100]
        inputs, feet, labels = data.gather(groups.ravel())
        pred = predict_grouped(model, inputs[:: groups.shape[1]], feet[: groups.shape[1]])
        true = table.to_classes(labels).reshape(len(groups), groups.shape[1], *labels.shape[1:])
        for k in range(groups.shape[1]):
            per_foot[k] += confusion_matrix(true[:, k], pred[k], table.n_classes)
    total = per_foot.sum(axis=0)
    worst = max(metrics_from_confusion(cm).rmse for cm in per_foot)
    return asdict(metrics_from_confusion(total)), float(worst)


def _planner_metrics(model, data, table, profile) -> dict:
    """Mean regret of the CNN's choice and the shares of choices within 3 cm of the workspace
    border, over the ball, flat and soft feet on ``regret_patches`` test patches."""
    from replicate.evaluate import foothold_regret, near_border_share, nominal_cell, predict
    from replicate.foot import PRESETS
    from replicate.labels import level_costs
    from replicate.planner import expected_classes

    feet = {name: (f.cp, f.cr) for name, f in PRESETS.items()}
    inputs, labels = data.patches("test", profile.regret_patches, feet)
    nominal = nominal_cell(inputs.shape[1:], "LF", profile.resolution)
    regret, cnn, own = [], [], []
    for name, (cp, cr) in feet.items():
        rows = np.tile(np.array([[cp, cr]], np.float32), (len(inputs), 1))
        network = expected_classes(predict(model, inputs, rows, probabilities=True))
        analytic = table.fractional_classes(level_costs(labels[name]))
        r = foothold_regret(
            analytic, network, nominal, profile.resolution, smoothing=profile.smoothing_cells
        )
        regret.append(r.summary()["mean regret [classes]"])
        cnn.append(near_border_share(inputs, r.network_cell, 0.03, profile.resolution))
        own.append(near_border_share(inputs, r.analytic_cell, 0.03, profile.resolution))
    return {
        "regret_mean": float(np.mean(regret)),
        "cnn_near_border": float(np.mean(cnn)),
        "labels_near_border": float(np.mean(own)),
    }


def score(model, dataset: Path) -> dict:
    """Every column of the tables for one trained network on its dataset."""
    from replicate.profiles import get_profile
    from replicate.rebalance import read_classes
    from replicate.shards import Dataset

    data = Dataset(dataset)
    table, _ = read_classes(dataset, data.metadata["config_key"])
    test, worst_trained = _split_metrics(model, data, table, "test")
    unseen, worst_unseen = _split_metrics(model, data, table, "unseen")
    return {
        **test,
        "worst_trained_rmse": worst_trained,
        "unseen_rmse": unseen["rmse"],
        "worst_unseen_rmse": worst_unseen,
        **_planner_metrics(model, data, table, get_profile("default")),
    }


def train_and_score(
    folder: Path,
    dataset: Path,
    config,
    recalibrate: int = 0,
    source: Path | None = None,
    label: dict | None = None,
) -> dict:
    """Train ``config`` on ``dataset`` into ``folder`` (resumed or reused when there), or take
    ``source``'s trained run, optionally recalibrate its BatchNorm statistics over
    ``recalibrate`` training batches, and score it (:func:`score`), cached with ``label`` as
    ``metrics.json`` in ``folder``."""
    import torch

    from replicate.checkpoint import load_checkpoint, model_from_checkpoint
    from replicate.rebalance import read_classes
    from replicate.shards import Dataset
    from replicate.storage import atomic_write_json
    from replicate.train import PatchBatches, random_batches, recalibrate_batchnorm
    from replicate.train import train as train_network

    cached = folder / "metrics.json"
    if cached.is_file():
        return json.loads(cached.read_text())
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    best = train_network(dataset, source or folder, config, resume=True, progress=False)
    seconds = time.perf_counter() - t0
    model = model_from_checkpoint(load_checkpoint(best))
    if recalibrate:
        data = Dataset(dataset)
        table, _ = read_classes(dataset, data.metadata["config_key"])
        batches = PatchBatches(data, "train", table)
        inputs = random_batches(batches, recalibrate, config, torch.device("cpu"), config.seed)
        recalibrate_batchnorm(model, inputs)
    result = {
        **(label or {}),
        "seed": config.seed,
        "train_steps": config.train_steps,
        "seconds": seconds,
        "cpu": cpu_model(),
        **score(model, dataset),
    }
    atomic_write_json(cached, result)
    return result


def run(budget: str, name: str, seed: int, out: str) -> dict:
    """Train (or reuse) and score one run of one variant of ``budget``."""
    from replicate.train import TrainConfig

    profile = TrainConfig.from_profile("default")
    if budget == "short":
        folder_name, overrides = VARIANTS[name]
        spec = {"train": {**_BASE, **overrides}}
        budget_fields = {
            "train_steps": SHORT_STEPS,
            "validation_every": SHORT_STEPS // 2,
            "warmup_steps": min(profile.warmup_steps, SHORT_STEPS // 10),
        }
    else:
        folder_name, spec = LEVERS[name]
        spec = {**spec, "train": {**FULL_BASE, **spec.get("train", {})}}
        budget_fields = {}
    root = Path(out)
    config = replace(
        profile, seed=seed, train_minutes=0.0, **budget_fields, **spec.get("train", {})
    )
    source = root / budget / spec["from"] / f"seed_{seed}" if "from" in spec else None
    result = train_and_score(
        root / budget / folder_name / f"seed_{seed}",
        dataset_for(spec.get("dataset", {}), root),
        config,
        spec.get("recalibrate", 0),
        source,
        {"budget": budget, "variant": name},
    )
    return result


def _cell(values: list[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.3f}"
    return f"{np.mean(values):.3f} ({min(values):.3f}-{max(values):.3f})"


def table(results: list[dict], budget: str) -> list[str]:
    """The markdown table of one budget: a row per variant, mean over seeds (seeds' range)."""
    names = [
        n
        for n in (VARIANTS if budget == "short" else LEVERS)
        if any(r["variant"] == n and r["budget"] == budget for r in results)
    ]
    if not names:
        return []
    rows = [r for r in results if r["budget"] == budget]
    seeds = sorted({r["seed"] for r in rows})
    steps = rows[0]["train_steps"]
    cpus = sorted({r["cpu"] for r in rows})
    lines = [
        f"{'Equal' if budget == 'short' else 'Full'} budget: {steps:,} optimiser steps per run, "
        f"seeds {', '.join(map(str, seeds))}; each cell the mean over the seeds (their range); "
        "test metrics on the whole test split (all patches x 13 feet), the unseen feet on the "
        "whole unseen split; regret and border shares over the ball, flat and soft feet on 200 "
        f"test patches (`benchmarks/ablation_train.py --budget {budget}`, {'; '.join(cpus)}, one "
        "thread per run).",
        "",
        "| variant | seeds | " + " | ".join(COLUMNS.values()) + " |",
        "|" + " --- |" * (len(COLUMNS) + 2),
    ]
    for name in names:
        mine = [r for r in rows if r["variant"] == name]
        cells = [_cell([r[k] for r in mine]) for k in COLUMNS]
        lines.append(f"| {name} | {len(mine)} | " + " | ".join(cells) + " |")
    return lines


#: The markers of the generated full-budget table in the committed ``ablation_train.md``.
PUBLISHED_BLOCK = (
    "<!-- full-budget:begin (benchmarks/ablation_train.py --publish; do not edit) -->",
    "<!-- full-budget:end -->",
)


#: Ball, flat and soft feet on this many test patches: the labels at the feasibility border.
BORDER_PATCHES = 200


def labels_at_the_border(dataset: Path, patches: int = BORDER_PATCHES) -> dict:
    """What a dataset's labels do at the feasibility border, for the ball, flat and soft feet on
    its first ``patches`` test patches: the infeasible share of the cells, the share that is
    feasible with an infeasible 4-neighbour (the border), and at those cells the class step up to
    the infeasible class (``n_classes - 1`` minus the cell's class: its mean, and the share >= 8
    classes, which eq. 13 prices at >= 64 a miss)."""
    from replicate.foot import PRESETS
    from replicate.rebalance import read_classes
    from replicate.shards import Dataset

    data = Dataset(dataset)
    table, _ = read_classes(dataset, data.metadata["config_key"])
    feet = {name: (f.cp, f.cr) for name, f in PRESETS.items()}
    _, labels = data.patches("test", patches, feet)
    infeasible, border, steps = [], [], []
    for name in feet:
        classes = table.to_classes(labels[name])
        out = classes == table.n_classes - 1
        near = np.zeros_like(out)
        near[:, 1:] |= out[:, :-1]
        near[:, :-1] |= out[:, 1:]
        near[:, :, 1:] |= out[:, :, :-1]
        near[:, :, :-1] |= out[:, :, 1:]
        edge = near & ~out
        infeasible.append(out.mean())
        border.append(edge.mean())
        steps.append(table.n_classes - 1 - classes[edge])
    steps = np.concatenate(steps)
    return {
        "infeasible_share": float(np.mean(infeasible)),
        "border_share": float(np.mean(border)),
        "step_to_infeasible_mean": float(steps.mean()),
        "step_to_infeasible_ge_8": float(np.mean(steps >= 8)),
    }


#: The columns of the labels' table: key -> header.
LABEL_COLUMNS = {
    "infeasible_share": "infeasible cells",
    "border_share": "border cells",
    "step_to_infeasible_mean": "mean step to infeasible [classes]",
    "step_to_infeasible_ge_8": "steps >= 8 classes",
}


def label_table(labels: dict[str, dict]) -> list[str]:
    """The markdown table of :func:`labels_at_the_border` per dataset (margin ramp)."""
    lines = [
        f"The labels at the feasibility border (ball, flat and soft feet, {BORDER_PATCHES} test "
        "patches of each dataset; a border cell is feasible with an infeasible 4-neighbour):",
        "",
        "| dataset | " + " | ".join(LABEL_COLUMNS.values()) + " |",
        "|" + " --- |" * (len(LABEL_COLUMNS) + 1),
    ]
    for name, row in labels.items():
        lines.append(f"| {name} | " + " | ".join(f"{row[k]:.3f}" for k in LABEL_COLUMNS) + " |")
    return lines


def published_block(results: list[dict], labels: dict[str, dict] | None = None) -> str:
    """The committed markdown of the full-budget runs: :func:`table` (and :func:`label_table`)
    between the markers."""
    extra = ["", *label_table(labels)] if labels else []
    return "\n".join([PUBLISHED_BLOCK[0], *table(results, "full"), *extra, PUBLISHED_BLOCK[1]])


def publish(results: list[dict], folder: Path, out: Path) -> None:
    """Write the full-budget ``results`` and the labels at the border of each lever's dataset to
    ``ablation_train_full.json`` in ``folder`` and replace the generated block of the
    ``ablation_train.md`` there (appended when the file has none)."""
    from replicate.storage import atomic_write_bytes, atomic_write_json

    full = sorted(
        (r for r in results if r["budget"] == "full"), key=lambda r: (r["variant"], r["seed"])
    )
    if not full:
        raise SystemExit("no full-budget run under --out to publish")
    labels = {}
    for _, spec in LEVERS.values():
        overrides = spec.get("dataset", {})
        key = ", ".join(f"{k} {v}" for k, v in overrides.items()) or "default"
        if key not in labels:
            labels[key] = labels_at_the_border(dataset_for(overrides, out))
    atomic_write_json(folder / "ablation_train_full.json", {"runs": full, "labels": labels})
    md = folder / "ablation_train.md"
    text = md.read_text() if md.is_file() else ""
    begin, end = PUBLISHED_BLOCK
    block = published_block(full, labels)
    if begin in text:
        head, rest = text.split(begin, 1)
        text = head + block + rest.split(end, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    atomic_write_bytes(md, text.encode())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--budget", choices=("short", "full"), default="full")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--only", nargs="*", default=None)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="data/ablation")
    parser.add_argument(
        "--publish",
        action="store_true",
        help="train nothing: publish the full-budget runs under --out to figures/default/",
    )
    args = parser.parse_args()
    out = Path(args.out)
    if args.publish:
        from replicate.paths import figures_dir

        found = sorted(out.glob("full/*/seed_*/metrics.json"))
        results = [json.loads(p.read_text()) for p in found]
        publish(results, figures_dir("default"), out)
        print((figures_dir("default") / "ablation_train.md").read_text())
        return
    names = args.only or list(VARIANTS if args.budget == "short" else LEVERS)
    if args.budget == "full":
        for name in names:  # the datasets of label changes first, two processes each
            dataset_for(LEVERS[name][1].get("dataset", {}), out)
    jobs = [(args.budget, n, s, str(out)) for s in args.seeds for n in names]
    with ProcessPoolExecutor(args.workers) as pool:  # a recalibration reuses another's runs
        first = [pool.submit(run, *job) for job in jobs if "from" not in _spec(*job[:2])]
        for f in first:
            f.result()
        for f in [pool.submit(run, *job) for job in jobs if "from" in _spec(*job[:2])]:
            f.result()
    results = [json.loads(p.read_text()) for p in sorted(out.glob("*/*/seed_*/metrics.json"))]
    lines = [*table(results, "short"), "", *table(results, "full")]
    print("\n".join(lines))
    (out / "ablation_train.json").write_text(json.dumps(results, indent=1))
    (out / "ablation_train.md").write_text("\n".join(lines) + "\n")


def _spec(budget: str, name: str) -> dict:
    return {} if budget == "short" else LEVERS[name][1]


if __name__ == "__main__":
    main()
