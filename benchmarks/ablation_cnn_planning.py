"""The CNN planning like the oracle (issue 38): the current network, the calibrated cost rule,
the wider terrain families, and their combination, measured at the ``default`` budget with two
seeds each, on the whole test split and on the platform's maps as walked.

    python benchmarks/ablation_cnn_planning.py train --variant wide --seed 0 [--out DIR]
    python benchmarks/ablation_cnn_planning.py score [--out DIR]   (DIR: data/cnn_planning)

``train`` builds what a variant needs and trains it (resumable: ``train(..., resume=True)``):

- ``current``: the ``default`` profile's training on the ``default`` dataset; seed 0 is the
  committed network (``figures/default/network/best.pt``, notebook 04's), so only seed 1 trains;
- ``wide``: the same training on a dataset of the same size whose world map holds the wider
  terrain families (``DatasetConfig.terrain_families = "wide"``, :data:`replicate.terrain.
  WIDE_TILE_KINDS`), labelled on the ``default`` dataset's scale (its label spec) and classed by
  its class table (:func:`replicate.rebalance.adopt_classes`), so both predict one set of classes
  and are scored on one test split.

The calibrated rule (``cost_rule="calibrated"``) trains nothing: a monotone map fit on each
network's validation split (:mod:`replicate.calibration`), either target: the isotonic map onto
the mean true class (``isotonic``) or the stretch that gives the labels' spread within 10 cm of
the nominal (``contrast``). ``score`` writes
``figures/default/ablation_cnn_planning.{md,json}``. A training run takes PyTorch's default
threads (both cores here, as notebook 04): run them one after another, never beside other work.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

VARIANTS = ("current", "wide")
SEEDS = (0, 1)
#: The cost rules scored: the default, and "calibrated" with each calibration target's map.
RULES = ("feasible_expectation", "isotonic", "contrast")
FEET = ("ball", "flat", "soft")
#: The platform's maps: the baseline's walks of seeds 0-1 (replicate.sim.recording).
PLATFORM_SEEDS = (0, 1)
FIGURES = Path("figures/default")
#: Validation patches (all 13 feet each) the calibrations are fit on: 300 of the 750.
VALIDATION_PATCHES = 300


def dataset(variant: str, out: Path) -> Path:
    """The dataset a variant trains on (built for ``wide`` on the default's scale)."""
    from replicate.dataset import DatasetConfig, synthesize
    from replicate.paths import dataset_dir
    from replicate.profiles import get_profile
    from replicate.rebalance import CLASSES_FILE, adopt_classes
    from replicate.shards import Dataset

    default = dataset_dir("default")
    if variant == "current":
        return default
    profile = get_profile("default")
    config = DatasetConfig.from_profile(profile, terrain_families="wide")
    folder = out / "datasets" / "wide"
    spec = Dataset(default).label_spec
    synthesize(config, folder, workers=profile.dataset_workers, progress=True, spec=spec)
    if not (folder / CLASSES_FILE).is_file():
        adopt_classes(folder, default)
    return folder


def network(variant: str, seed: int, out: Path) -> Path:
    """The ``best.pt`` of a variant's seed (the committed one for ``current`` seed 0)."""
    from replicate.paths import default_network

    if variant == "current" and seed == 0:
        return default_network()
    return out / variant / f"seed_{seed}" / "best.pt"


def train_variant(variant: str, seed: int, out: Path) -> Path:
    from replicate.train import TrainConfig, train

    target = network(variant, seed, out)
    if target.is_file():
        return target
    data = dataset(variant, out)
    config = replace(TrainConfig.from_profile("default"), seed=seed, train_minutes=0.0)
    t0 = time.perf_counter()
    best = train(data, target.parent, config, resume=True, progress=True)
    print(f"{variant} seed {seed}: {time.perf_counter() - t0:.0f} s -> {best}")
    if best != target:
        shutil.copyfile(best, target)
    return target


def score_network(variant: str, seed: int, out: Path, maps: dict, references: dict) -> dict:
    """Every number of one network under each rule (cached as JSON under ``out/scores``);
    ``references``: the oracle's and the baseline's plans per (maps, foot), shared by every
    network (one label spec for all: the wide dataset adopts the default's)."""
    from replicate.calibration import (
        fit_contrast_stretch,
        reliability_curve,
        validation_pairs,
    )
    from replicate.checkpoint import load_checkpoint
    from replicate.contrast import compare_on_maps, summarise_comparison
    from replicate.foot import get_foot
    from replicate.monotone import MonotoneMap
    from replicate.paths import dataset_dir
    from replicate.planner import CnnPlanner
    from replicate.rebalance import read_classes
    from replicate.shards import Dataset
    from replicate.storage import atomic_write_json

    cached = out / "scores" / f"{variant}_seed_{seed}.json"
    if cached.is_file():
        return json.loads(cached.read_text())
    sys.path.insert(0, str(Path(__file__).parent))
    from ablation_train import _split_metrics

    path = network(variant, seed, out)
    own = dataset(variant, out)
    default = Dataset(dataset_dir("default"))
    normalisers = default.label_spec.normalisers
    cnn = CnnPlanner.from_checkpoint(path, backend="eager", threads=None)
    # both fit on the first VALIDATION_PATCHES patches of its own dataset's validation split
    expected, true = validation_pairs(cnn, own, VALIDATION_PATCHES)
    mapping, curve = MonotoneMap.fit(expected, true), reliability_curve(expected, true)
    stretch = fit_contrast_stretch(cnn, own, VALIDATION_PATCHES)
    maps_by_rule = {"isotonic": mapping, "contrast": stretch}
    planners = {"feasible_expectation": cnn} | {
        rule: CnnPlanner(
            cnn.model,
            cnn.table,
            height_range=cnn.height_range,
            threads=None,
            cost_rule="calibrated",
            calibration=m,
            eager=cnn.eager,
        )
        for rule, m in maps_by_rule.items()
    }
    after = reliability_curve(mapping(expected), true)
    table, _ = read_classes(dataset_dir("default"), default.metadata["config_key"])
    test, _ = _split_metrics(cnn.model, default, table, "test")
    result = {
        "variant": variant,
        "seed": seed,
        "network": _relative(path),
        "model_sha256": load_checkpoint(path)["model_sha256"],
        "test_rmse": test["rmse"],
        "test_feasible_rmse": test["feasible_rmse"],
        "calibration": {rule: m.as_dict() for rule, m in maps_by_rule.items()},
        "validation_patches": VALIDATION_PATCHES,
        "reliability_gap": curve.gap(),
        "reliability_gap_calibrated": after.gap(),
        "reliability": {
            "expected": curve.expected.tolist(),
            "true": curve.true.tolist(),
            "cells": curve.cells.tolist(),
        },
        "rules": {},
    }
    for rule, planner in planners.items():
        result["rules"][rule] = {}
        for where, sets in maps.items():
            result["rules"][rule][where] = {}
            for foot in FEET:
                m, n, legs = sets[foot]
                compared = compare_on_maps(
                    planner,
                    None,  # the oracle and the baseline: their plans are the references
                    None,
                    m,
                    n,
                    legs,
                    get_foot(foot),
                    normalisers,
                    reference=references[where, foot],
                )
                result["rules"][rule][where][foot] = summarise_comparison(compared)
    atomic_write_json(cached, result)
    return result


def evaluation_maps(out: Path) -> dict:
    """The maps every network is scored on: the whole test split of the ``default`` dataset
    (the LF leg's nominal) and the platform's maps as the baseline's walks saw them."""
    from replicate.evaluate import nominal_cell
    from replicate.foot import PRESETS
    from replicate.paths import dataset_dir, default_network
    from replicate.profiles import get_profile
    from replicate.shards import Dataset
    from replicate.sim.recording import record_platform_maps

    data = Dataset(dataset_dir("default"))
    feet = {name: (f.cp, f.cr) for name, f in PRESETS.items()}
    inputs, _ = data.patches("test", 10**9, feet)
    inputs = inputs.astype(np.float32)
    nominal = nominal_cell(inputs.shape[1:], "LF")
    test = {f: (inputs, [nominal] * len(inputs), ["LF"] * len(inputs)) for f in FEET}
    recorded = record_platform_maps(get_profile("default"), default_network(), PLATFORM_SEEDS)
    platform = {}
    for foot in FEET:
        part = recorded.select(foot)
        platform[foot] = (part.maps, [tuple(n) for n in part.nominals], list(part.legs))
    return {"test": test, "platform": platform}


def score_all(out: Path) -> None:
    """Score every trained network found (:func:`score_network`) and write the table."""
    from replicate.contrast import reference_plans
    from replicate.foot import get_foot
    from replicate.paths import dataset_dir, default_network
    from replicate.planner import BaselinePlanner, OraclePlanner
    from replicate.shards import Dataset

    maps = evaluation_maps(out)
    oracle, baseline = OraclePlanner.from_checkpoint(default_network()), BaselinePlanner()
    normalisers = Dataset(dataset_dir("default")).label_spec.normalisers
    references = {
        (where, foot): reference_plans(oracle, baseline, *sets[foot], get_foot(foot), normalisers)
        for where, sets in maps.items()
        for foot in FEET
    }
    results = [
        score_network(v, s, out, maps, references)
        for v in VARIANTS
        for s in SEEDS
        if network(v, s, out).is_file()
    ]
    write_table(results)


def write_table(results: list[dict]) -> None:
    """``figures/default/ablation_cnn_planning.md`` (:func:`render_table`) and its JSON."""
    from replicate.storage import atomic_write_bytes, atomic_write_json

    atomic_write_bytes(FIGURES / "ablation_cnn_planning.md", render_table(results).encode())
    atomic_write_json(FIGURES / "ablation_cnn_planning.json", {"runs": results})


#: The test RMSE of the committed network (notebook 05) and the most a winner may add to it.
RMSE_TODAY, RMSE_MARGIN = 1.436, 0.05


def _mean_regret(runs: list[dict], rule: str) -> float:
    """The mean over seeds, feet and both sets of maps of the CNN's mean regret [classes] on the
    oracle's eq. 1 objective: how far its choices are from the oracle's, what "plans like the
    oracle" means."""
    return float(
        np.mean(
            [
                r["rules"][rule][where][foot]["regret_mean"]
                for r in runs
                for where in r["rules"][rule]
                for foot in FEET
            ]
        )
    )


def winner(results: list[dict]) -> tuple[str, str, float, float]:
    """The (variant, rule) of the lowest mean regret among those whose mean test RMSE is at
    most :data:`RMSE_TODAY` + :data:`RMSE_MARGIN`, with its regret and RMSE."""
    best = None
    for variant in VARIANTS:
        runs = [r for r in results if r["variant"] == variant]
        if not runs:
            continue
        rmse = float(np.mean([r["test_rmse"] for r in runs]))
        if rmse > RMSE_TODAY + RMSE_MARGIN:
            continue
        for rule in RULES:
            regret = _mean_regret(runs, rule)
            if best is None or regret < best[2]:
                best = (variant, rule, regret, rmse)
    return best


def render_table(results: list[dict]) -> str:
    """The table of every scored network and rule (the seeds' mean and range)."""
    rows = []
    for variant in VARIANTS:
        runs = [r for r in results if r["variant"] == variant]
        if not runs:
            continue
        for rule in RULES:
            name = {
                "feasible_expectation": variant,
                "isotonic": f"{variant} + calibrated (isotonic)",
                "contrast": f"{variant} + contrast stretch",
            }[rule]
            cells = [
                name,
                ", ".join(str(r["seed"]) for r in runs),
                _mean(runs, "test_rmse"),
                f"{_mean_regret(runs, rule):.3f}",
            ]
            for where in ("test", "platform"):
                for foot in FEET:
                    numbers = [r["rules"][rule][where][foot] for r in runs]
                    share = [n["realised_share"][0] for n in numbers]
                    matched = [n["realised_share_matched"][0] for n in numbers]
                    ratio = [n["spread_ratio_5cm"][0] for n in numbers]
                    moved = [100 * n["moved_share_cnn"] for n in numbers]
                    cells.append(" / ".join(_range(v) for v in (share, matched, ratio, moved)))
            rows.append("| " + " | ".join(cells) + " |")
    header = (
        "| variant | seeds | test RMSE | mean regret [classes] | "
        + " | ".join(f"{w} {f}" for w in ("test", "platform") for f in FEET)
        + " |"
    )
    return "\n".join(
        [
            "# The CNN planning like the oracle (issue 38)",
            "",
            "Written by `benchmarks/ablation_cnn_planning.py score`. Each network at the `default`",
            "budget (3,500 steps); seed 0 of `current` is the committed network. Test RMSE on the",
            "whole test split of the `default` dataset (eq. 13). Per maps and foot, four numbers,",
            "each the seeds' mean (their range): the share of the oracle's J_e gain over the",
            "baseline the CNN realises at alpha_d 35 (`contrast.realised_share`), the same with",
            "the CNN's map stretched to the oracle's spread on each map (a diagnostic of how much",
            "of the gap is contrast), the median over maps of the CNN's spread over the oracle's",
            "within 5 cm of the nominal (`contrast.map_contrast`), and the share of the CNN's",
            "choices moved more than 3 cm [%]. `test`: every test patch (LF nominal);",
            "`platform`: the platform's maps as the baseline's walks of seeds 0-1 saw them",
            "(`sim.recording`). Each share's 95 % bootstrap interval over maps, the slopes, the",
            "regrets and the calibrations are in `ablation_cnn_planning.json`; notebook 05 draws",
            "the committed network's.",
            *_missing_seeds(results),
            "",
            header,
            "| " + " | ".join(["---"] * (4 + 2 * len(FEET))) + " |",
            *rows,
            "",
            *_verdict(results),
            "",
        ]
    )


def _missing_seeds(results: list[dict]) -> list[str]:
    """A line naming the variants with fewer than :data:`SEEDS` scored."""
    short = [
        f"`{v}` (seeds {', '.join(str(r['seed']) for r in results if r['variant'] == v)} of "
        f"{', '.join(map(str, SEEDS))}; `train --variant {v} --seed <k>` trains the rest)"
        for v in VARIANTS
        if {r["seed"] for r in results if r["variant"] == v} < set(SEEDS)
    ]
    return ["", "Not yet complete: " + "; ".join(short) + "."] if short else []


def _verdict(results: list[dict]) -> list[str]:
    """The adoption rule's outcome, in words written from the table's numbers."""
    if not results:
        return ["No network scored."]
    variant, rule, regret, rmse = winner(results)
    current = _mean_regret([r for r in results if r["variant"] == "current"], RULES[0])
    name = {
        "feasible_expectation": "the default rule",
        "isotonic": "the isotonic calibration",
        "contrast": "the contrast stretch",
    }[rule]
    same = variant == "current" and rule == RULES[0]
    return [
        "Adoption rule: the lowest mean regret (the CNN's choices against the oracle's on the "
        f"oracle's eq. 1 objective, over the feet and both sets of maps) among the rows whose "
        f"test RMSE is at most {RMSE_TODAY} + {RMSE_MARGIN}. Lowest: `{variant}` with {name} "
        f"({regret:.3f} classes, test RMSE {rmse:.3f}; the current default {current:.3f}): "
        + ("the default planner stays as it is." if same else "it becomes the default planner.")
    ]


def _relative(path: Path) -> str:
    """``path`` from the repository's root (never an absolute path in a committed file)."""
    from replicate.paths import project_root

    path = Path(path).resolve()
    try:
        return str(path.relative_to(project_root()))
    except ValueError:
        return path.name


def _range(values: list[float], digits: int = 2) -> str:
    values = [v for v in values if np.isfinite(v)]
    if not values:
        return "n/a"
    if len(values) == 1:
        return f"{values[0]:.{digits}f}"
    return f"{np.mean(values):.{digits}f} ({min(values):.{digits}f}-{max(values):.{digits}f})"


def _mean(runs: list[dict], key: str) -> str:
    return _range([r[key] for r in runs], 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("command", choices=("train", "dataset", "score"))
    parser.add_argument("--variant", choices=VARIANTS, default="current")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("data/cnn_planning"))
    args = parser.parse_args()
    if args.command == "dataset":
        print(dataset(args.variant, args.out))
    elif args.command == "train":
        train_variant(args.variant, args.seed, args.out)
    else:
        score_all(args.out)


if __name__ == "__main__":
    main()
