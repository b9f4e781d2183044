"""Notebook 07's findings: the alpha_d study's trends and crossing shares."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from replicate.claims.words import FEET, PLANNER_WORDS, join, side, sides_phrase

__all__ = [
    "render_study",
]


def render_study(results: Mapping[str, Any]) -> str:
    """What the alpha_d study shows: the trends' sides per measure, foot and planner, and the
    crossing shares at the low and the high end."""
    study = results["07_alpha_d_study"]["study"]
    trend = {(r["foot"], r["planner"], r["measure"]): r for r in study["trend_per_doubling"]}
    planners = sorted({p for _, p, _ in trend}, key=["cnn", "oracle"].index)

    def arms(measure: str) -> dict[str, str]:
        return {
            f"{f}|{p}": side(trend[f, p, measure]["low"], trend[f, p, measure]["high"])
            for f in FEET
            for p in planners
            if (f, p, measure) in trend
        }

    def describe(keys: Sequence[str]) -> str:
        if len(keys) == len(FEET) * len(planners):
            return "every foot and both planners"
        return join(f"{PLANNER_WORDS[k.split('|')[1]]} with {k.split('|')[0]} feet" for k in keys)

    def trends(measure: str) -> str:
        # an empty trend table (one alpha_d, or a study too small for a slope) says so
        return sides_phrase(arms(measure), _TREND, describe) or "not measured (no slope)"

    stale = (
        "They were walked by an earlier version of the simulation (the block says *stale*), "
        "with the older network of `figures/study/network`; `make study` reruns them. "
        if study.get("drawn_stale")
        else ""
    )
    text = (
        f"What the committed walks show ({study['walks']} of {study['walks_planned']} walks). "
        + stale
        + "Per doubling of alpha_d, `J_e` at touchdown changes: "
        + trends("step_j_e_touchdown")
        + ". The share of footholds moved more than 3 cm: "
        + trends("step_moved_share")
        + ". Max |roll|: "
        + trends("max_abs_roll_deg")
        + ". Speed: "
        + trends("mean_speed_mps")
        + "."
    )
    summary = [a for a in study["summary"] if a["planner"] != "baseline"]
    low = [a for a in summary if a["alpha_d"] <= 10]
    poor: dict[tuple[str, str], list[str]] = {}
    for a in low:
        if a["crossed"] < 0.5 * a["runs"]:
            poor.setdefault((a["planner"], a["foot"]), []).append(f"{a['alpha_d']:g}")
    if poor:
        text += (
            " At alpha_d 10 and below, fewer than half of the runs cross for "
            + join(
                f"{PLANNER_WORDS[p]} with {f} feet (alpha_d {', '.join(values)})"
                for (p, f), values in poor.items()
            )
            + " (they fall or get stuck: notebook 07's outcomes)."
        )
    high = [a for a in summary if a["alpha_d"] >= 35]
    short = [a for a in high if a["crossed"] < 0.9 * a["runs"]]
    if high:  # no arm at alpha_d 35 or above: nothing to say of them
        text += " From alpha_d 35 up, " + (
            "every arm crosses in at least 90 % of its runs."
            if not short
            else "every arm crosses in at least 90 % of its runs but "
            + join(
                f"{PLANNER_WORDS[a['planner']]} with {a['foot']} feet at {a['alpha_d']:g} "
                f"({a['crossed']} of {a['runs']})"
                for a in short
            )
            + "."
        )
    text += _reach(study.get("outcomes", []))
    text += (
        " A slope is one number over a curve that bends (notebook 07's figure), not a claim "
        "that the change is linear in log alpha_d."
    )
    return text + "\n"


_TREND = {"above": "up", "below": "down", "zero": "no trend"}

#: Issue 37's bound on the share of runs with any IK failure at alpha_d 35: the baseline's plus
#: this many [share].
REACH_BOUND = 0.10


def _reach(outcomes: Sequence[Mapping[str, Any]]) -> str:
    """Issue 37's reach criterion at alpha_d 35 from notebook 07's outcomes: per foot, the runs
    with any IK failure of each planner, and which arms are within the baseline's share plus
    :data:`REACH_BOUND`; empty where the outcomes do not hold it."""
    rows = [o for o in outcomes if "ik_failed" in o]
    base = {o["foot"]: o for o in rows if o["planner"] == "baseline"}
    arms = [o for o in rows if o["planner"] != "baseline" and o["alpha_d"] == 35.0]
    arms = [o for o in arms if o["foot"] in base]
    if not arms:
        return ""

    def count(o: Mapping[str, Any]) -> str:
        return f"{o['ik_failed']} of {o['runs']}"

    feet = [f for f in FEET if any(o["foot"] == f for o in arms)]
    per_foot = [
        f"{foot} feet "
        + join(
            f"{PLANNER_WORDS[o['planner']]} {count(o)}"
            for o in sorted(arms, key=lambda o: o["planner"])
            if o["foot"] == foot
        )
        + f" against the baseline's {count(base[foot])}"
        for foot in feet
    ]
    over = [
        f"{PLANNER_WORDS[o['planner']]} with {o['foot']} feet"
        for o in arms
        if o["ik_failed_rate"] > base[o["foot"]]["ik_failed_rate"] + REACH_BOUND + 1e-12
    ]
    bound = f"the baseline's share plus {REACH_BOUND * 100:g} points"
    verdict = f"every arm is within {bound}" if not over else f"above {bound}: " + join(over)
    return (
        " Runs with any IK failure at alpha_d 35 (a fall's own last ticks included): "
        + "; ".join(per_foot)
        + f"; {verdict}."
    )
