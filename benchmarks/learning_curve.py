"""Learning curve of the ``default`` training (issue: labels and training): test RMSE (eq. 13)
against the budget of optimiser steps, the same training at every budget (warm-up, then a cosine
to zero at the budget's end; 32 patches x 1 foot, the distance term at 0.01), and the budget a
power law through the measured points puts at RMSE 1.0.

    python benchmarks/learning_curve.py [--steps 1750 7000 12000] [--seeds 0]
                                        [--out data/learning_curve]

Each budget trains from scratch on ``data/default/dataset`` (one thread per run, two at a time,
runs kept in ``--out`` and reused) and is scored like ``ablation_train.py`` (the whole test
split, all patches x 13 feet). Writes ``learning_curve.md`` and ``.json`` into ``--out``.
"""

from __future__ import annotations

from replicate.environ import set_one_thread

set_one_thread()

# isort: split
import argparse  # noqa: E402
import json  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from ablation_train import train_and_score  # noqa: E402

from replicate.cpu import cpu_model  # noqa: E402


def power_law(steps: np.ndarray, rmse: np.ndarray) -> tuple[float, float]:
    """Least-squares fit of ``log rmse = log c - a log steps``: ``(c, a)``."""
    slope, intercept = np.polyfit(np.log(steps), np.log(rmse), 1)
    return float(np.exp(intercept)), float(-slope)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, nargs="+", default=[1750, 7000, 12000])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--out", default="data/learning_curve")
    args = parser.parse_args()
    from dataclasses import replace

    from replicate.paths import dataset_dir
    from replicate.train import TrainConfig

    # the committed curve's configuration: the distance term at 0.01 (default's before issue 27)
    profile = replace(TrainConfig.from_profile("default"), train_minutes=0.0, distance_loss=0.01)
    with ProcessPoolExecutor(2) as pool:
        futures = {
            (s, seed): pool.submit(
                train_and_score,
                Path(args.out) / f"steps_{s}" / f"seed_{seed}",
                dataset_dir("default"),
                replace(profile, train_steps=s, seed=seed),
            )
            for s in args.steps
            for seed in args.seeds
        }
        runs = [{"steps": s, **f.result()} for (s, _), f in futures.items()]
    results = []
    for s in sorted(set(args.steps)):  # mean over the seeds per budget
        mine = [r for r in runs if r["steps"] == s]
        keys = ("rmse", "accuracy", "feasible_rmse", "infeasible_recall", "seconds")
        results.append(
            {"steps": s, "seeds": len(mine)}
            | {k: float(np.mean([r[k] for r in mine])) for k in keys}
        )
    steps = np.array([r["steps"] for r in results], dtype=float)
    rmse = np.array([r["rmse"] for r in results])
    lines = [
        "Learning curve of the `default` training, test metrics on the whole test split (all "
        f"patches x 13 feet), mean over seeds {', '.join(map(str, args.seeds))} "
        f"(`benchmarks/learning_curve.py`, {cpu_model()}, one thread per run).",
        "",
        "| optimiser steps | rmse | accuracy | feasible_rmse | infeasible_recall | seconds |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        lines.append(
            f"| {r['steps']} | {r['rmse']:.3f} | {r['accuracy']:.3f} | {r['feasible_rmse']:.3f} "
            f"| {r['infeasible_recall']:.3f} | {r['seconds']:.0f} |"
        )
    fit = None
    if len(results) >= 2:
        c, a = power_law(steps, rmse)
        needed = (c / 1.0) ** (1.0 / a) if a > 0 else float("inf")
        fit = {"c": c, "exponent": a, "steps_for_rmse_1": needed}
        lines += [
            "",
            f"Power law through the points: RMSE = {c:.2f} x steps^-{a:.3f}; RMSE 1.0 at about "
            f"{needed:,.0f} steps ({needed / 3500:.1f}x the `default` budget of 3,500).",
        ]
    print("\n".join(lines))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "learning_curve.json").write_text(
        json.dumps({"runs": runs, "means": results, "fit": fit}, indent=1)
    )
    (out / "learning_curve.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
