"""README's block of the committed alpha_d study (``figures/study/results.json``): per foot and
planner the change per doubling of alpha_d, the detectable difference beside it."""

from __future__ import annotations

from typing import Any

from replicate.results.format import (
    FEET,
    PLANNERS,
    PRIMARY_ALPHA_D,
    STUDY_TRENDS,
    cells_or_not_run,
    markdown_table,
    primary_detectable,
    slope_text,
    study_planners,
    trend_row,
)
from replicate.results.provenance import lookup

__all__ = [
    "README_STUDY_BEGIN",
    "README_STUDY_END",
    "README_STUDY_PROFILE",
    "render_readme_study",
]


#: The study's README block: notebook 07's trends, from the committed ``study`` results.
README_STUDY_BEGIN = "<!-- study:begin (generated from figures/study/results.json; do not edit) -->"


README_STUDY_END = "<!-- study:end -->"


README_STUDY_PROFILE = "study"


def render_readme_study(results: dict[str, Any]) -> str:
    """The README's study block: walks committed, and per foot and planner the change per
    doubling of alpha_d of each :data:`STUDY_TRENDS` measure with its 95 % interval, the smallest
    detectable difference in mean max |roll| beside it."""
    key = "07_alpha_d_study.study"
    lines = [
        f"Generated from [`results.json`](figures/{README_STUDY_PROFILE}/results.json) of the "
        f"committed study by `replicate.results` (`make study` refreshes it): "
        + cells_or_not_run(
            lambda: [
                f"{lookup(results, key + '.walks')} of "
                f"{lookup(results, key + '.walks_planned')} walks committed"
            ],
            1,
        )[0]
        + _stale_note(results, key)
        + ". Change per doubling of alpha_d (least-squares slope over log2 alpha_d of every "
        "distinct walk of alpha_d 5-140), 95 % interval; an interval that holds zero is no trend; "
        f"detectable difference at alpha_d {PRIMARY_ALPHA_D:g}, over the runs that crossed.",
        "",
    ]

    def cells(foot: str, planner: str) -> list[str]:
        trend = lookup(results, key + ".trend_per_doubling")
        out = []
        for measure, _, spec in STUDY_TRENDS:
            r = trend_row(trend, foot, planner, measure)
            out.append(slope_text(r, spec) if r["runs"] else "n/a")
        detectable = [
            d["detectable_difference"]
            for d in primary_detectable(lookup(results, key + ".detectable_max_abs_roll_deg"))
            if d["foot"] == foot
        ]
        known = [d for d in detectable if d is not None and d == d]  # None / NaN: too few runs
        out.append(f"{known[0]:.2f} deg" if known else "n/a")
        return out

    header = [
        "feet",
        "planner",
        *(label for _, label, _ in STUDY_TRENDS),
        "detectable difference, max abs. roll",
    ]
    try:
        planners = study_planners(lookup(results, key + ".trend_per_doubling"))
    except KeyError:
        planners = []
    rows = [
        [foot, PLANNERS[planner], *cells_or_not_run(lambda f=foot, p=planner: cells(f, p), 5)]
        for foot in FEET
        for planner in planners or ("cnn", "oracle")
    ]
    return "\n".join([*lines, *markdown_table(header, rows)]) + "\n"


def _stale_note(results: dict[str, Any], key: str) -> str:
    """What the study block says of walks of an earlier simulation."""
    try:
        stale = bool(lookup(results, key + ".drawn_stale"))
    except KeyError:
        return ""
    return (
        " (**stale**: walked by an earlier version of the simulation, not this code's; "
        "`make study` reruns them)"
        if stale
        else ""
    )
