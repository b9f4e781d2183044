"""Notebooks 01-04's findings (issue 39: each notebook ends with a conclusion generated from its
results): the foot model and the leg's kinematics, the dataset, the rebalancing against Table I,
the training run. Each rule reads only its notebook's own JSON (``results[<notebook>]``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from replicate.claims.words import FEET, feet_phrase, join, pct
from replicate.paper import DATASET, TABLE_I, TRAINING

__all__ = [
    "render_dataset",
    "render_foot_model",
    "render_rebalancing",
    "render_training",
]


def _more_or_less(ours: float, theirs: float, digits: int = 2) -> str:
    """``"higher than"``, ``"lower than"`` or ``"equal to"`` at ``digits`` decimals."""
    a, b = round(ours, digits), round(theirs, digits)
    return "higher than" if a > b else "lower than" if a < b else "equal to"


def render_foot_model(results: Mapping[str, Any]) -> str:
    """Fig. 4: whether each foot's own choice costs it less (smoothed ``J_e``) than the other
    feet's choices; the share of a flat patch's cells a leg can stand on, by reason."""
    r = results["01_foot_model"]
    cross = r["fig4"]["cross_cost"]  # cost of foot -> at the choice of -> smoothed J_e
    own_best = [f for f in FEET if all(cross[f][f] < cross[f][g] for g in FEET if g != f)]
    others = [f for f in FEET if f not in own_best]
    pairs = "; ".join(
        f"{f} {cross[f][f]:.3f} at its own against "
        + ", ".join(f"{cross[f][g]:.3f} at {g}'s" for g in FEET if g != f)
        for f in FEET
    )
    if not others:
        text = (
            "On Fig. 4's terrain each foot's own choice is where it fits best: the smoothed "
            f"`J_e` of every foot is lowest at its own choice ({pairs})."
        )
    else:
        text = (
            "On Fig. 4's terrain the smoothed `J_e` of "
            + (f"{feet_phrase(own_best)} is lowest at its own choice, of " if own_best else "")
            + f"{feet_phrase(others)} not ({pairs})."
        )
    flat = r["kinematics"]["flat_ground_at_standing_height"]
    causes = {
        "outside the workspace": flat["outside_workspace_fraction"],
        "a leg-terrain collision": flat["leg_collision_fraction"],
        "a self-collision": flat["self_collision_fraction"],
    }
    named = [f"{pct(v)} {name}" for name, v in causes.items() if round(100 * v) > 0]
    text += (
        f" On flat ground at the standing hip height "
        f"({r['kinematics']['standing_hip_height_m']:.3f} m) {pct(flat['feasible_fraction'])} "
        "of the 40 x 40 patch is feasible for the LF leg"
        + (f" (infeasible: {join(named)})" if named else "")
        + "."
    )
    return text + "\n"


def render_dataset(results: Mapping[str, Any]) -> str:
    """The dataset's size against Sec. IV-B's, its infeasible share and its largest cause."""
    d = results["02_dataset_synthesis"]["dataset"]
    rows = d["rows"]
    feet = DATASET["feet"]
    per_foot = (rows["train"] + rows["val"] + rows["test"]) // feet
    causes = {k: v for k, v in d["infeasible_causes"].items() if k != "infeasible"}
    largest = max(causes, key=causes.get)
    return (
        f"The dataset holds {d['patches']:,} patches labelled for the {feet} training feet, "
        f"{per_foot:,} maps per foot against the paper's {DATASET['maps_per_foot']:,} "
        f"({rows['train']:,} training, {rows['val']:,} validation and {rows['test']:,} test "
        f"rows; {rows['unseen']:,} rows on {d['unseen_patches']:,} further patches for the "
        f"{rows['unseen'] // max(d['unseen_patches'], 1)} unseen feet). "
        f"{pct(d['infeasible_fraction'])} of its cells are infeasible; the largest cause is "
        f"{largest.replace('_', ' ')} ({pct(causes[largest])} of the cells of the patches "
        "checked).\n"
    )


def render_rebalancing(results: Mapping[str, Any]) -> str:
    """Algorithm 1 against Table I: classes, SEI (eq. 10) and mean bin width, raw and after."""
    r = results["03_rebalancing"]["rebalancing"]
    raw, pre = TABLE_I["raw"], TABLE_I["preprocessed"]
    return (
        f"Algorithm 1 merges the {r['raw_classes']} label levels into {r['classes']} classes "
        f"(Table I: {pre['classes']}); the SEI (eq. 10) rises from {r['raw_sei']:.2f} to "
        f"{r['sei']:.2f}, {_more_or_less(r['sei'], pre['sei'])} Table I's {pre['sei']:.2f} "
        f"after (from {raw['sei']:.2f}), and the mean bin width is {r['mean_bin_width']:.1f} "
        f"levels (Table I: {pre['mean_bin_width']:.1f}). {pct(r['infeasible_fraction'])} of the "
        "labels are the infeasible class.\n"
    )


def render_training(results: Mapping[str, Any]) -> str:
    """The run: steps, why it stopped, the epochs against Sec. IV-D's, the best validation."""
    t = results["04_training"]["training"]
    reason = {
        "steps": "its step budget",
        "early stopping": "early stopping",
        "time budget": "the wall-time safety net (the profile's result is not reached)",
    }.get(t["stop_reason"], str(t["stop_reason"]))
    return (
        f"Training ran {t['steps_run']:,} optimiser steps ({t['epochs_run']:.1f} passes over the "
        f"training patches against the paper's {TRAINING['epochs_run']} epochs) and ended by "
        f"{reason}. The lowest validation RMSE, {t['best_val_rmse']:.3f} classes (accuracy "
        f"{t['best_val_accuracy']:.3f}), came at step {t['best_step']:,}: that network is "
        "`best.pt`.\n"
    )
