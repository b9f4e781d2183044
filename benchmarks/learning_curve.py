"""Learning curve of the ``default`` training (issue: labels and training): test RMSE (eq. 13)
against the budget of optimiser steps, the same training at every budget (warm-up, then a cosine
to zero at the budget's end; 32 patches x 1 foot, the distance term at 0.01), and the budget a
power law through the measured points puts at RMSE 1.0.

    python benchmarks/learning_curve.py [--steps 1750 7000 12000] [--patches 200]
                                        [--out /tmp/learning_curve]

Each budget trains from scratch on ``data/default/dataset`` (one thread per run, two at a time,
runs kept in ``--out`` and reused) and is scored like ``ablation_train.py`` (the same test
patches x 13 feet). Writes ``learning_curve.md`` and ``.json`` into ``--out``.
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
from ablation_train import _cpu, run  # noqa: E402

DEFAULT = "32 x 1 + distance term 0.01 (default)"


def power_law(steps: np.ndarray, rmse: np.ndarray) -> tuple[float, float]:
    """Least-squares fit of ``log rmse = log c - a log steps``: ``(c, a)``."""
    slope, intercept = np.polyfit(np.log(steps), np.log(rmse), 1)
    return float(np.exp(intercept)), float(-slope)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, nargs="+", default=[1750, 7000, 12000])
    parser.add_argument("--patches", type=int, default=200)
    parser.add_argument("--out", default="/tmp/learning_curve")
    args = parser.parse_args()
    with ProcessPoolExecutor(2) as pool:
        futures = {
            s: pool.submit(run, DEFAULT, s, args.patches, str(Path(args.out) / f"steps_{s}"))
            for s in args.steps
        }
        results = [{"steps": s, **f.result()} for s, f in futures.items()]
    results.sort(key=lambda r: r["steps"])
    steps = np.array([r["steps"] for r in results], dtype=float)
    rmse = np.array([r["rmse"] for r in results])
    lines = [
        f"Learning curve of the `default` training, test metrics on {args.patches} test patches "
        f"x 13 feet (`benchmarks/learning_curve.py`, {_cpu()}, one thread per run).",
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
    (out / "learning_curve.json").write_text(json.dumps({"runs": results, "fit": fit}, indent=1))
    (out / "learning_curve.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
