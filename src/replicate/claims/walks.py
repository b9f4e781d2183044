"""Notebook 06's findings: the platform walks, per step, whole run and foothold."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from replicate.claims.words import (
    FEET,
    MEASURE_WORDS,
    PLANNER_WORDS,
    capital,
    feet_phrase,
    join,
    range_pct,
    side,
    sides_phrase,
)

__all__ = [
    "render_walks",
]


def _platform(results: Mapping[str, Any]) -> Mapping[str, Any]:
    return results["06_platform_runs"]["platform"]


def render_walks(results: Mapping[str, Any]) -> str:
    """What the walks found: each bullet from notebook 06's intervals (the per-step table, the
    whole-run and first-metre differences, the foothold table, the crossing counts)."""
    platform = _platform(results)
    steps = {(s["planner"], s["foot"], s["measure"]): s for s in platform["steps"]}
    moved = {(o["planner"], o["foot"]): o for o in platform["foothold_offsets"]}
    differences = {(r["planner"], r["foot"]): r for r in platform["differences"]}
    planners = [p for p in ("cnn", "oracle") if any(k[0] == p for k in steps)]

    def step_sides(planner: str, measure: str) -> dict[str, str]:
        return {
            f: side(steps[planner, f, measure]["low"], steps[planner, f, measure]["high"])
            for f in FEET
            if (planner, f, measure) in steps
        }

    bullets = []
    # 1. what the planners do: moved share, J_e at touchdown
    parts = []
    for planner in planners:
        shares = [moved[planner, f]["moved_share"] for f in FEET if (planner, f) in moved]
        j_e = sides_phrase(
            step_sides(planner, "j_e_touchdown"),
            {"below": "lower", "above": "higher", "zero": "no different"},
        )
        parts.append(
            f"{capital(PLANNER_WORDS[planner])} moves {range_pct(shares)} of the footholds by "
            f"over 3 cm (per foot), and its walking foot lands where the analytic cost `J_e` "
            f"is, against the baseline's, {j_e}."
        )
    bullets.append("**What the planners do.** " + " ".join(parts))
    # 2. tilt: whole run and first metre, and the tilt residual per stance
    parts = []
    for planner in planners:
        sides = {}
        for f in FEET:
            row = differences.get((planner, f))
            if row is None:
                continue
            for key, value in row.items():
                if key.endswith("_difference_ci95"):
                    measure = key.removesuffix("_difference_ci95")
                    sides[(f, measure)] = side(*value)
        off_zero = {k: s for k, s in sides.items() if s != "zero"}
        if not off_zero:
            parts.append(
                f"{capital(PLANNER_WORDS[planner])} minus the baseline in max |roll| and |pitch| "
                "holds zero for every foot, over the whole run and over the first metre (every "
                "interval)"
            )
        else:
            listed = [
                f"{'more' if where == 'above' else 'less'} with {f} feet in "
                f"{MEASURE_WORDS.get(measure, measure)}"
                for (f, measure), where in sorted(off_zero.items())
            ]
            parts.append(
                f"{capital(PLANNER_WORDS[planner])} tilts the base as the baseline does (intervals "
                f"holding zero) but {join(listed)}"
            )
            raised = sorted({f for (f, _), s in off_zero.items() if s == "above"})
            for f in raised:
                change = moved[planner, f]["height_change_m"]
                parts[-1] += (
                    f" (its {f}-foot footholds lie {abs(change) * 100:.1f} cm "
                    f"{'higher' if change > 0 else 'lower'} than the nominals on average)"
                )
    residual = {
        (planner, f): s
        for planner in planners
        for f, s in step_sides(planner, "tilt_residual_deg").items()
    }
    residual_words = (
        "the tilt residual per stance holds zero for both planners and every foot"
        if set(residual.values()) <= {"zero"}
        else "the tilt residual per stance differs from the baseline's for "
        + join(f"{PLANNER_WORDS[p]} with {f} feet" for (p, f), s in residual.items() if s != "zero")
    )
    bullets.append("**Tilt.** " + ". ".join(parts) + f". {capital(residual_words)}.")
    # 3. slip
    slip = {
        (planner, f): s for planner in planners for f, s in step_sides(planner, "slip_m").items()
    }
    groups = {
        where: [
            f"{PLANNER_WORDS[p]}'s {f}-foot stances" for (p, f), s in slip.items() if s == where
        ]
        for where in ("below", "above", "zero")
    }
    words = []
    if groups["below"]:
        words.append(f"{join(groups['below'])} slip less than the baseline's (below zero)")
    if groups["above"]:
        words.append(f"{join(groups['above'])} more (above zero)")
    if groups["zero"]:
        words.append(f"{join(groups['zero'])} no differently (holding zero)")
    bullets.append("**Slip.** " + capital("; ".join(words)) + ".")
    # 4. crossing
    failed = [
        (row["planner"], row["foot"], row["falls"], row["stuck"])
        for row in platform["summary"]
        if row["falls"] + row["stuck"]
    ]
    runs = sum(row["runs"] for row in platform["summary"])
    if not failed:
        bullets.append(f"**Crossing.** Every one of the {runs} runs crosses the platform.")
    else:
        listed = join(
            f"{PLANNER_WORDS[p]} with {f} feet: "
            + join([f"{falls} fell"] * bool(falls) + [f"{stuck} stuck"] * bool(stuck))
            for p, f, falls, stuck in failed
        )
        total = sum(falls + stuck for _, _, falls, stuck in failed)
        bullets.append(
            f"**Crossing.** {runs - total} of {runs} runs cross the platform ({listed})."
        )
    cnn_j_e = step_sides("cnn", "j_e_touchdown")
    cnn_tilt = {
        side(*value)
        for (planner, _), row in differences.items()
        if planner == "cnn"
        for key, value in row.items()
        if key.endswith("_difference_ci95")
    }
    lower = [f for f, where in cnn_j_e.items() if where == "below"]
    verdict = (
        f"In this simulation, on this platform, the CNN's foot-shape-aware footholds lower the "
        f"cost model's contact cost at touchdown for {feet_phrase(lower) if lower else 'no foot'}"
    )
    verdict += (
        " and leave the measured tilt as the baseline's (every interval holds zero)."
        if cnn_tilt <= {"zero"}
        else "; the measured tilt differs from the baseline's where the tilt bullet says."
    )
    return "\n".join(f"- {b}" for b in bullets) + "\n\n" + verdict + "\n"
