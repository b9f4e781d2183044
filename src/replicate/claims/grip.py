"""Notebook 08's findings: the grip bench's checks, J_e against grip, the grip study."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from replicate.claims.words import GRIP_NAMES, PLANNER_WORDS, defined, join, side, sides_phrase

__all__ = [
    "render_grip",
]


_GRIP_WORDS = {
    "below": "lower",
    "above": "higher",
    "zero": "no different",
}


def render_grip(results: Mapping[str, Any]) -> str:
    """What the grip bench and the grip study show: the analytic checks per engine, per grip
    (slide ratio, tip moment), engine and mu the feet whose grip falls (rho below zero), rises
    or shows no relation with J_e, and at each low mu per measure the planners' differences to
    the baseline. An interval that is undefined (too few cells or runs) is counted, not read as
    holding zero; a grip that is the same at every cell (the ball's tip moment, 0 by the
    contact model) is named as such."""
    grip = results["08_grip"]
    checks, survey, study = grip["checks"], grip["survey"], grip["study"]
    engines = checks["by_engine"]
    failed = sorted({f"{r['foot']} ({r['case']})" for r in checks["failed"]})
    text = (
        "The grip bench passes "
        + join(f"{v['passed']} of {v['checks']} analytic checks in {k}" for k, v in engines.items())
        + (f" (failing: {join(failed)})" if failed else "")
        + f"; the engines agree within 10 % on {checks['cases_agreeing']} of {checks['cases']} "
        "cases."
    )
    words = {"below": "falls with J_e", "above": "rises with J_e", "zero": "no relation"}
    for grip_key, grip_name in GRIP_NAMES.items():
        rows = [r for r in survey["correlations"] if r["cost"] == "j_e" and r["grip"] == grip_key]
        if not rows:
            continue
        text += (
            f" J_e against the {grip_name} ({survey['cells_per_foot']} cells per foot, Spearman's "
            "rho, 95 % bootstrap interval; the premise predicts rho below zero):"
        )
        same = [r for r in rows if r["cells"] >= 3 and not defined(r["rho"], r["rho"])]  # constant
        constant = sorted({r["foot"] for r in same})
        few = sum(not defined(r["rho_low"], r["rho_high"]) for r in rows) - len(same)
        for engine, mu in sorted({(r["engine"], r["mu"]) for r in rows}):
            sides = {
                r["foot"]: side(r["rho_low"], r["rho_high"])
                for r in rows
                if (r["engine"], r["mu"]) == (engine, mu) and defined(r["rho_low"], r["rho_high"])
            }
            if sides:
                text += f" {engine} at mu {mu:g}: " + sides_phrase(sides, words, join) + "."
        if constant:
            text += f" The {grip_name} is the same at every cell for {join(constant)} (no rho)."
        if few:
            text += (
                f" {few} of {len(rows)} foot, engine and mu cases have too few cells for an "
                "interval."
            )
    text += f" The grip study: {study['walks']} of {study['walks_planned']} walks committed."
    differences = study["differences"]
    measures = {
        "max_abs_roll_deg": "max |roll|",
        "step_slip_m": "mean stance slip",
        "fell_share": "the share that fell",
    }
    unknown = 0
    for mu in sorted({d["friction"] for d in differences if d["friction"] < 0.8}):
        for measure, name in measures.items():
            arms = [d for d in differences if d["friction"] == mu and d["measure"] == measure]
            unknown += sum(not defined(d["low"], d["high"]) for d in arms)
            sides = {
                f"{d['planner']}|{d['foot']}": side(d["low"], d["high"])
                for d in arms
                if defined(d["low"], d["high"])
            }
            if not sides:
                continue

            def describe(keys: Sequence[str]) -> str:
                return join(
                    f"{PLANNER_WORDS[k.split('|')[0]]} with {k.split('|')[1]} feet" for k in keys
                )

            text += (
                f" At mu {mu:g}, {name} against the baseline: "
                + sides_phrase(sides, _GRIP_WORDS, describe)
                + "."
            )
    if unknown:
        text += (
            f" {unknown} planner, foot and measure cases at mu below 0.8 have too few runs for an "
            "interval."
        )
    return text + "\n"
