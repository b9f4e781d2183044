"""README's findings on the full-budget training ablation (issue 27), written from the committed
``figures/default/ablation_train_full.json`` (``benchmarks/ablation_train.py --publish``): each
lever against the run it varies, on the means of its seeds, with whether every seed agrees."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from replicate.claims.words import join

__all__ = ["ABLATION_FILE", "DISTANCE_PREFIX", "FOOT_TARGET", "RMSE_TARGET", "render_ablation"]

#: Where the committed full-budget ablation lives (the claim block's source).
ABLATION_FILE = "figures/default/ablation_train_full.json"
#: Issue 27's target for the test RMSE [classes] and for each foot's.
RMSE_TARGET = 1.2
FOOT_TARGET = 1.4
#: The distance-term levers' names: ``"distance term <value>"``.
DISTANCE_PREFIX = "distance term "
_DEFAULT, _EQUAL, _RECALIBRATED = "default", "equal class weights", "BatchNorm recalibration"


def _by_variant(runs: Sequence[Mapping[str, Any]]) -> dict[str, dict[int, Mapping[str, Any]]]:
    """variant (its name before any ``:``) -> seed -> run."""
    out: dict[str, dict[int, Mapping[str, Any]]] = {}
    for run in runs:
        out.setdefault(run["variant"].split(":")[0], {})[int(run["seed"])] = run
    return out


def _named(variants: Mapping[str, Any], fragment: str) -> str | None:
    return next((v for v in variants if fragment in v and v != _DEFAULT), None)


def _mean(seeds: Mapping[int, Mapping[str, Any]], key: str) -> float:
    return float(np.mean([run[key] for run in seeds.values()]))


def _direction(a: float, b: float, lower: str = "lower", higher: str = "higher") -> str:
    return lower if a < b else higher if a > b else "the same"


def render_ablation(committed: Mapping[str, Any], distance_loss: float | None = None) -> str:
    """The levers paragraph: whether any reaches the targets, the lowest mean test RMSE (both
    seeds below the default's or not; its border share and regret), whether the ``default``
    profile trains with it (``distance_loss``: the profile's), equal class weights' infeasible
    recall and feasible RMSE, the BatchNorm recalibration per seed, and the margin ramps'
    label step to the infeasible class and border share."""
    runs = _by_variant(committed["runs"])
    default = runs[_DEFAULT]
    names = (r["variant"] for r in committed["runs"])
    default_name = next(n for n in names if n.split(":")[0] == _DEFAULT)
    levers = {v: s for v, s in runs.items() if v != _DEFAULT}
    seeds = sorted({len(s) for s in runs.values()})
    rmse_reached = [v for v, s in runs.items() if _mean(s, "rmse") <= RMSE_TARGET]
    feet_reached = [
        v
        for v, s in runs.items()
        if max(_mean(s, "worst_trained_rmse"), _mean(s, "worst_unseen_rmse")) <= FOOT_TARGET
    ]
    if not rmse_reached and not feet_reached:
        reach = f"none brings the test RMSE to {RMSE_TARGET} or every foot below {FOOT_TARGET}"
    else:
        reach = "; ".join(
            part
            for part in (
                f"{join(rmse_reached)} bring the test RMSE to {RMSE_TARGET}"
                if rmse_reached
                else "",
                f"{join(feet_reached)} every foot below {FOOT_TARGET}" if feet_reached else "",
            )
            if part
        )
    text = (
        "The levers aimed at that border, each trained at the full `default` budget with "
        f"{join(str(n) for n in seeds)} seeds and scored on the whole test split "
        f"([ablation](figures/default/ablation_train.md)): {reach}. "
    )
    best = min(runs, key=lambda v: _mean(runs[v], "rmse"))
    if best == _DEFAULT:
        text += "The run they vary scored the lowest test RMSE of all. "
    else:
        every = max(r["rmse"] for r in runs[best].values()) < min(
            r["rmse"] for r in default.values()
        )
        border = _direction(
            _mean(runs[best], "border_error_share"), _mean(default, "border_error_share")
        )
        regret = _direction(_mean(runs[best], "regret_mean"), _mean(default, "regret_mean"))
        text += (
            f"The {best} scored the lowest mean test RMSE"
            + (
                ", each of its seeds below each of the default's"
                if every
                else ", not every one of its seeds below every one of the default's"
            )
            + f", with a {border} border share and a {regret} regret"
        )
        if best.startswith(DISTANCE_PREFIX) and distance_loss is not None:
            value = float(best[len(DISTANCE_PREFIX) :])
            adopted = abs(value - distance_loss) < 1e-12
            trained = re.search(r"distance ([0-9.]+)", default_name)
            at = f" at {trained.group(1)}" if trained else ""
            text += (
                ", and the `default` profile now trains with it (the committed run; every row of "
                f"the ablation, its default's included, trained{at})"
                if adopted
                else f"; the `default` profile trains with a distance term of {distance_loss}"
            )
        text += ". "
    equal = _named(levers, _EQUAL)
    if equal:
        recall = _direction(
            _mean(runs[equal], "infeasible_recall"),
            _mean(default, "infeasible_recall"),
            "missed more",
            "took fewer",
        )
        feasible = _direction(
            _mean(runs[equal], "feasible_rmse"),
            _mean(default, "feasible_rmse"),
            "lowered",
            "raised",
        )
        text += (
            f"Equal class weights instead of eq. 12's {recall} infeasible cells for feasible ones "
            f"and {feasible} the feasible cells' RMSE. "
        )
    recalibrated = _named(levers, _RECALIBRATED)
    if recalibrated:
        pairs = [
            (run["rmse"], default[seed]["rmse"])
            for seed, run in runs[recalibrated].items()
            if seed in default
        ]
        worse = sum(a > b for a, b in pairs)
        every = "both" if len(pairs) == 2 else f"all {len(pairs)}"
        verdict = (
            f"worse on {every} seeds"
            if worse == len(pairs)
            else f"better on {every} seeds"
            if worse == 0
            else f"worse on {worse} of {len(pairs)} seeds"
        )
        text += f"A BatchNorm recalibration pass made the network {verdict}. "
    labels = committed.get("labels", {})
    ramps = sorted(v for v in levers if v.startswith("margin ramp"))
    if ramps and labels:
        base_step = labels[_DEFAULT]["step_to_infeasible_mean"]
        steps = [
            abs(labels[key]["step_to_infeasible_mean"] - base_step)
            for key in labels
            if key.startswith("margin_scale")
        ]
        lower_border = [
            v
            for v in ramps
            if _mean(runs[v], "border_error_share") < _mean(default, "border_error_share")
        ]
        sizes = join(v[len("margin ramp ") :] for v in ramps)
        text += (
            f"A wider kinematic margin ramp ({sizes}) moves the labels' step from a border cell "
            f"up to the infeasible class by at most {max(steps):.2f} class (the class table is "
            "rebalanced per dataset) and "
            + (
                f"lowered the border's share for {join(lower_border)}."
                if lower_border
                else "did not lower the border's share."
            )
        )
    return text.rstrip() + "\n"
