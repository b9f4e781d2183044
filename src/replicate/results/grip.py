"""Notebook 08's numbers in ``results.md`` and README (issue 41): the grip bench's analytic
checks, J_e against grip, and the grip study's planners against the baseline, each rendered
from ``results.json`` (:mod:`replicate.results` registers them).

:data:`GRIP_ROWS` are ``results.md`` rows, ``(what, keys, render, paper, note)`` as
:class:`replicate.results.Row` takes them; :func:`render_readme_grip` is README's block of the
committed grip study (``figures/grip/results.json``, refreshed by ``make grip``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from replicate.claims.words import GRIP_NAMES

__all__ = [
    "GRIP_PROFILE",
    "GRIP_ROWS",
    "README_GRIP_BEGIN",
    "README_GRIP_END",
    "render_readme_grip",
]

#: The profile whose committed results README's grip block quotes.
GRIP_PROFILE = "grip"
README_GRIP_BEGIN = "<!-- grip:begin (generated from figures/grip/results.json; do not edit) -->"
README_GRIP_END = "<!-- grip:end -->"
_FEET = ("ball", "flat", "soft")
_PLANNERS = {"cnn": "ours (CNN)", "oracle": "exact oracle"}
_ENGINES = ("pybullet", "mujoco")
_SURVEY_FEET = ("ball", "flat", "soft", "model(2.4,2.4)", "model(0,0)", "model(-2.4,0)")


def _survey_columns(correlations: list[dict[str, Any]]) -> list[tuple[str, float]]:
    """The (engine, mu) pairs a survey ran (the profile's ``grip_engines`` x ``grip_frictions``),
    the engines in the bench's order, mu from high to low."""
    pairs = {(r["engine"], r["mu"]) for r in correlations}
    rank = {e: k for k, e in enumerate(_ENGINES)}
    return sorted(pairs, key=lambda p: (rank.get(p[0], len(rank)), p[0], -p[1]))


def _defined(*values: Any) -> bool:
    return all(v is not None and v == v for v in values)


def _rho(row: dict[str, Any] | None) -> str:
    if row is None:
        return "not run"
    if not _defined(row["rho"]):
        return f"n/a ({row['cells']} cells{', constant' if row['cells'] >= 3 else ''})"
    if not _defined(row["rho_low"], row["rho_high"]):
        return f"{row['rho']:+.2f}"
    return f"{row['rho']:+.2f} [{row['rho_low']:+.2f}, {row['rho_high']:+.2f}]"


def _checks(checks: dict[str, Any]) -> str:
    engines = "; ".join(
        f"{engine} {v['passed']} of {v['checks']}" for engine, v in checks["by_engine"].items()
    )
    return f"{engines}; engines agree on {checks['cases_agreeing']} of {checks['cases']} cases"


def _survey_row(label: str, grip: str) -> Callable[[list[dict[str, Any]]], str]:
    def render(correlations: list[dict[str, Any]]) -> str:
        cells = []
        for engine, mu in _survey_columns(correlations):
            row = _find(correlations, label, engine, mu, "j_e", grip)
            cells.append(f"{engine} {mu:g}: {_rho(row)}")
        return "; ".join(cells) or "not run"

    return render


def _find(rows, foot, engine, mu, cost, grip) -> dict[str, Any] | None:
    for r in rows:
        if (r["foot"], r["engine"], r["mu"], r["cost"], r["grip"]) == (
            foot,
            engine,
            mu,
            cost,
            grip,
        ):
            return r
    return None


def _walks(study: dict[str, Any]) -> str:
    return f"{study['walks']} of {study['walks_planned']} walks committed ({study['profile']})"


#: ``results.md`` rows of notebook 08.
GRIP_ROWS: tuple[tuple[str, tuple[str, ...], Callable[..., str], str, str], ...] = (
    (
        "Grip bench (notebook 08): analytic checks passed",
        ("08_grip.checks",),
        _checks,
        "not measured (the premise: a fitting foothold gives 'maximum contact surface')",
        "Coulomb on a plane and a 10 deg incline, a flat sole's tip; docs/grip.md",
    ),
    *(
        (
            f"J_e against {name}, {foot} (Spearman rho, 95 % bootstrap)",
            ("08_grip.survey.correlations",),
            _survey_row(foot, grip),
            "not measured",
            "premise predicts rho < 0; grip_cells per foot, stratified over J_e levels",
        )
        for grip, name in GRIP_NAMES.items()
        for foot in _SURVEY_FEET
        if (grip, foot) != ("tip_moment_nm", "ball")  # the ball's is 0: a point contact
    ),
    (
        "Grip study (make grip): walks committed",
        ("08_grip.study",),
        _walks,
        "none (the paper walks at one friction)",
        "mu 0.3, 0.4, 0.8 x 3 feet x 3 planners x 20 seeds + flat-ground controls",
    ),
)


def _difference(
    rows: list[dict[str, Any]],
    mu: float,
    foot: str,
    planner: str,
    measure: str,
    scale: float,
    unit: str,
) -> str:
    for d in rows:
        if (d["friction"], d["foot"], d["planner"], d["measure"]) == (mu, foot, planner, measure):
            if not _defined(d["difference"]):
                return "n/a"
            value = f"{scale * d['difference']:+.2f}"
            if _defined(d["low"], d["high"]):
                value += f" [{scale * d['low']:+.2f}, {scale * d['high']:+.2f}]"
            return f"{value}{unit} ({d['runs']} vs {d['baseline_runs']})"
    return "n/a"


def _fell(outcomes: list[dict[str, Any]], mu: float, foot: str, planner: str) -> str:
    for o in outcomes:
        if (o["terrain"], o["friction"], o["foot"], o["planner"]) == (
            "platform",
            mu,
            foot,
            planner,
        ):
            return f"{o['fell']} of {o['runs']}"
    return "n/a"


def render_readme_grip(results: dict[str, Any]) -> str:
    """README's grip block: walks committed, then per mu, foot and foot-aware planner the
    difference to the baseline in max |roll| (smoothed) and mean stance slip with 95 % Welch
    intervals (runs in brackets) and the falls beside the baseline's; then J_e against the slide
    ratio per foot, engine and mu."""
    try:
        grip = results["08_grip"]
        study, survey = grip["study"], grip["survey"]
    except KeyError:
        return "Not run: `make grip` has not written figures/grip/results.json.\n"
    lines = [
        "Generated from [`results.json`](figures/grip/results.json) of the committed grip study "
        f"by `replicate.results.grip` (`make grip` refreshes it): {_walks(study)}. Each planner "
        "minus the baseline at the same mu, 95 % Welch interval over runs (planner runs vs "
        "baseline runs: max |roll| over the runs that neither fell nor got stuck, slip over every "
        "run); negative: less tilt or slip.",
        "",
        "| mu | feet | planner | max abs. roll [deg] | mean stance slip [mm] | fell (baseline) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    differences, outcomes = study["differences"], study["outcomes"]
    columns = _survey_columns(survey["correlations"])
    for mu in sorted({d["friction"] for d in differences}):
        for foot in _FEET:
            for planner, name in _PLANNERS.items():
                roll = _difference(differences, mu, foot, planner, "max_abs_roll_deg", 1.0, "")
                slip = _difference(differences, mu, foot, planner, "step_slip_m", 1000.0, "")
                base = _fell(outcomes, mu, foot, "baseline")
                fell = f"{_fell(outcomes, mu, foot, planner)} ({base})"
                lines.append(f"| {mu:g} | {foot} | {name} | {roll} | {slip} | {fell} |")
    for grip, name in GRIP_NAMES.items():
        lines += [
            "",
            f"J_e against the {name}, Spearman rho [95 % bootstrap] over "
            f"{survey['cells_per_foot']} cells per foot (the premise predicts rho < 0):",
            "",
            "| foot | " + " | ".join(f"{e} mu {m:g}" for e, m in columns) + " |",
            "| --- | " + " | ".join("---" for _ in columns) + " |",
        ]
        for foot in dict.fromkeys(r["foot"] for r in survey["correlations"]):
            cells = [
                _rho(_find(survey["correlations"], foot, e, m, "j_e", grip)) for e, m in columns
            ]
            lines.append(f"| {foot} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
