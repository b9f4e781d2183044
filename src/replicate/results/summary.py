"""README's block of the ``default`` profile's numbers (between :data:`README_BEGIN` and
:data:`README_END`): one function per table (:data:`SUMMARY_TABLES`)."""

from __future__ import annotations

import functools
from typing import Any

from replicate.paper import DATASET, FIG6_MAX_COST_SAMPLES, LATENCY_MS, PLATFORM, TABLE_I, TRAINING
from replicate.paper import RESULTS as PAPER
from replicate.results.format import (
    EPOCH_KEYS,
    FEET,
    PLANNERS,
    STEP_REPORT,
    cells_or_not_run,
    crossed_text,
    diff_text,
    difference_key,
    markdown_table,
    paper_difference,
    platform_key,
    row_epochs,
    step_report,
    step_text,
)
from replicate.results.provenance import lookup

__all__ = [
    "README_BEGIN",
    "README_END",
    "README_PROFILE",
    "SUMMARY_TABLES",
    "render_readme_summary",
]


#: The README's generated block lies between these two lines (:func:`refresh_readme`).
README_BEGIN = "<!-- results:begin (generated from figures/default/results.json; do not edit) -->"


README_END = "<!-- results:end -->"


#: The only profile whose numbers the README quotes (its figures are the committed ones).
README_PROFILE = "default"


def _labels_table(r: dict[str, Any]) -> list[str]:
    """Table I, Table II: labels, rebalancing, training."""
    get = functools.partial(lookup, r)
    reb = "03_rebalancing.rebalancing"
    cells = DATASET["feet"] * DATASET["maps_per_foot"] * DATASET["patch_cells"] ** 2
    t1 = TABLE_I
    lines = [
        "**Labels, rebalancing, training** (Table I, Table II)",
        "",
    ]
    rows = [
        [
            "SEI (eq. 10) over all classes, raw -> rebalanced",
            *cells_or_not_run(
                lambda: [f"{get(reb + '.raw_sei'):.2f} -> {get(reb + '.sei'):.2f}"], 1
            ),
            f"{t1['raw']['sei']:.2f} -> {t1['preprocessed']['sei']:.2f}",
        ],
        [
            "SEI over the feasible classes, raw -> rebalanced",
            *cells_or_not_run(
                lambda: [
                    f"{get(reb + '.raw_sei_feasible'):.2f} -> {get(reb + '.sei_feasible'):.2f}"
                ],
                1,
            ),
            "not reported",
        ],
        [
            "classes, mean bin width [levels]",
            *cells_or_not_run(
                lambda: [f"{get(reb + '.classes')}, {get(reb + '.mean_bin_width'):.1f}"], 1
            ),
            f"{t1['preprocessed']['classes']}, {t1['preprocessed']['mean_bin_width']}",
        ],
        [
            "infeasible share of the label cells",
            *cells_or_not_run(
                lambda: [f"{get('02_dataset_synthesis.dataset.infeasible_fraction'):.0%}"], 1
            ),
            f"{FIG6_MAX_COST_SAMPLES / cells:.0%} (Fig. 6's caption)",
        ],
        [
            "network parameters",
            *cells_or_not_run(lambda: [f"{get('04_training.network.parameters'):,}"], 1),
            PAPER["parameters"],
        ],
        [
            "training: epochs over the training rows (a patch with one foot)",
            *cells_or_not_run(
                lambda: [
                    f"{row_epochs(*(get(k) for k in EPOCH_KEYS)):.2f} over "
                    f"{get('02_dataset_synthesis.dataset.rows.train'):,} "
                    f"(on {get('04_training.training.device')})"
                ],
                1,
            ),
            f"{TRAINING['epochs_run']} (dataset: {DATASET['feet']} feet x "
            f"{DATASET['maps_per_foot']:,} maps)",
        ],
    ]
    lines += markdown_table(["", "ours", "paper"], rows)
    return lines


def _metrics_table(r: dict[str, Any]) -> list[str]:
    """The test metrics (eq. 13)."""
    get = functools.partial(lookup, r)
    net = "05_rmse_heatmap.network"
    lines: list[str] = []

    def metrics(key: str) -> list[str]:
        m = get(key)
        return [
            f"{m['accuracy']:.3f}",
            f"{m['rmse']:.2f}",
            f"{m['within_one']:.3f}",
            f"{m['miou']:.3f}",
        ]

    lines += ["", "**Test metrics** (eq. 13; RMSE in classes)", ""]
    lines += markdown_table(
        ["test split", "accuracy", "RMSE", "within one class", "mean IoU"],
        [
            ["ours, trained feet", *cells_or_not_run(lambda: metrics(net + ".test"), 4)],
            ["ours, the 12 unseen feet", *cells_or_not_run(lambda: metrics(net + ".unseen"), 4)],
            [
                "authors' released model (their data)",
                *cells_or_not_run(lambda: metrics(net + ".released"), 4),
            ],
        ],
    )
    return lines


def _regret_table(r: dict[str, Any]) -> list[str]:
    """Foothold regret."""
    get = functools.partial(lookup, r)
    net = "05_rmse_heatmap.network"
    lines: list[str] = []
    # Regret is in classes (eq. 9 on the class index); results written before it, in levels.
    try:
        unit = "classes" if "median regret [classes]" in get(f"{net}.regret.ball") else "levels"
    except (KeyError, TypeError):
        unit = "classes"

    def regret(foot: str) -> list[str]:
        row = get(f"{net}.regret.{foot}")
        return [
            f"{row[f'median regret [{unit}]']:.2f}",
            f"{row[f'mean regret [{unit}]']:.2f}",
            f"{row['median distance [m]'] * 100:.0f} cm",
        ]

    scale = "the fractional class index" if unit == "classes" else "the 0-255 label scale"
    lines += [
        "",
        "**Foothold regret** (analytic cost at the network's choice minus the optimum, "
        f"on {scale})",
        "",
    ]
    lines += markdown_table(
        ["feet", f"median [{unit}]", f"mean [{unit}]", "median distance to the optimum"],
        [[foot, *cells_or_not_run(lambda f=foot: regret(f), 3)] for foot in FEET],
    )
    return lines


def _offline_table(r: dict[str, Any]) -> list[str]:
    """Planners offline (Fig. 9, Sec. VII-C) and their latency."""
    get = functools.partial(lookup, r)
    lines: list[str] = []
    lines += [
        "",
        "**Planners offline** (Fig. 9, Sec. VII-C): mean analytic `J_e` at each "
        "planner's choice (lower fits the foot better), median latency per 40 x 40 map",
        "",
    ]
    offline_rows = [
        [
            foot,
            *cells_or_not_run(
                lambda f=foot: [
                    f"{get(f'05_rmse_heatmap.offline.{p}.{f}.J_e_mean'):.3f}" for p in PLANNERS
                ],
                3,
            ),
        ]
        for foot in FEET
    ]
    paper_latency = {
        "cnn": f"{LATENCY_MS['cnn_per_map']} ms onboard",
        "oracle": "not in the paper",
        "baseline": "{}-{} ms per candidate".format(*LATENCY_MS["baseline_per_candidate"]),
    }
    latency_key = {"cnn": "cnn_batch1", "oracle": "oracle", "baseline": "baseline"}
    offline_rows.append(
        [
            "latency [ms]",
            *cells_or_not_run(
                lambda: [
                    f"{get(f'05_rmse_heatmap.latency_ms.{latency_key[p]}'):.1f}" for p in PLANNERS
                ],
                3,
            ),
        ]
    )
    offline_rows.append(["paper latency", *(paper_latency[p] for p in PLANNERS)])
    lines += markdown_table(["", *PLANNERS.values()], offline_rows)
    return lines


def _crossed_table(r: dict[str, Any]) -> list[str]:
    """Platform runs that crossed."""
    get = functools.partial(lookup, r)
    distance = "06_platform_runs.platform.distance_m"
    lines: list[str] = []
    lines += [
        "",
        "**Platform runs** (Sec. VI, in PyBullet): runs, one per seed, that crossed the whole "
        f"distance ({cells_or_not_run(lambda: [f'{get(distance)} m'], 1)[0]})",
        "",
    ]
    lines += markdown_table(
        ["feet", *PLANNERS.values()],
        [
            [
                foot,
                *cells_or_not_run(
                    lambda f=foot: [crossed_text(get(platform_key(f, p))) for p in PLANNERS], 3
                ),
            ]
            for foot in FEET
        ],
    )
    return lines


def _first_metre_table(r: dict[str, Any]) -> list[str]:
    """Max |roll|, |pitch| over the first metre."""
    get = functools.partial(lookup, r)
    lines: list[str] = []

    def first_metre(foot: str, planner: str) -> str:
        row = get(platform_key(foot, planner))
        return f"{row['max_abs_roll_deg_1m']:.1f}, {row['max_abs_pitch_deg_1m']:.1f}"

    lines += [
        "",
        "Max |roll|, |pitch| [deg] over the first metre, where every run "
        "compares like for like (mean over seeds; intervals in results.md):",
        "",
    ]
    lines += markdown_table(
        ["feet", "ours (CNN)", "baseline", "paper: ours", "paper: baseline"],
        [
            [
                foot,
                *cells_or_not_run(
                    lambda f=foot: [first_metre(f, "cnn"), first_metre(f, "baseline")], 2
                ),
                f"{PLATFORM[foot]['ours']['roll']:.2f}, {PLATFORM[foot]['ours']['pitch']:.2f}",
                f"{PLATFORM[foot]['baseline']['roll']:.2f}, "
                f"{PLATFORM[foot]['baseline']['pitch']:.2f}",
            ]
            for foot in ("ball", "soft")
        ],
    )
    return lines


def _difference_table(r: dict[str, Any]) -> list[str]:
    """Ours minus the baseline, max |pitch| and |roll|."""
    get = functools.partial(lookup, r)
    lines: list[str] = []

    def difference(foot: str) -> list[str]:
        row = get(difference_key(foot))
        return [diff_text(row, "max_abs_pitch_deg"), diff_text(row, "max_abs_roll_deg")]

    lines += [
        "",
        "Ours (CNN) minus the baseline, mean max |pitch| and |roll| over the whole run [deg], "
        "95 % Welch interval (negative: ours tilts the base less):",
        "",
    ]
    lines += markdown_table(
        ["feet", "pitch", "roll", "paper (one run each)"],
        [
            [
                foot,
                *cells_or_not_run(lambda f=foot: difference(f), 2),
                paper_difference(foot).removesuffix(" (one run each, real robot)")
                if foot in PLATFORM
                else "not in the paper",
            ]
            for foot in FEET
        ],
    )
    return lines


def _steps_table(r: dict[str, Any]) -> list[str]:
    """The per-step measures against the baseline."""
    get = functools.partial(lookup, r)
    lines: list[str] = []
    lines += [
        "",
        "Per step, what a foot-aware planner is for (notebook 06's mechanism): ours (CNN) and the "
        "oracle minus the baseline, mean over runs of each run's mean over its steps on the "
        "platform, 95 % Welch interval (negative: lower cost, less slip, a base closer to what "
        "the feet predict, fewer moves):",
        "",
    ]
    try:
        report = step_report(get("06_platform_runs.platform.steps"))
    except KeyError:
        report = STEP_REPORT
    lines += markdown_table(
        ["feet", "planner", *(label for _, label, _ in report)],
        [
            [
                foot,
                label,
                *cells_or_not_run(
                    lambda f=foot, p=planner: [
                        step_text(get("06_platform_runs.platform.steps"), f, p, m)
                        for m, _, _ in report
                    ],
                    len(report),
                ),
            ]
            for foot in FEET
            for planner, label in (("cnn", "ours (CNN)"), ("oracle", "exact oracle"))
        ],
    )
    return lines


def _offsets_table(r: dict[str, Any]) -> list[str]:
    """Where the planners put the feet."""
    get = functools.partial(lookup, r)
    lines: list[str] = []

    def offsets(foot: str, planner: str) -> str:
        row = get(f"06_platform_runs.platform.foothold_offsets.foot={foot}&planner={planner}")
        return (
            f"{row['median_distance_m'] * 100:.1f} cm, {row['moved_share']:.0%}, "
            f"{row['height_change_m'] * 100:+.2f} cm"
        )

    lines += [
        "",
        "Where the planners put the feet on the platform (all seeds): median distance from the "
        "nominal, share moved more than 3 cm, mean height change of the terrain (negative: down):",
        "",
    ]
    lines += markdown_table(
        ["feet", *PLANNERS.values()],
        [
            [foot, *cells_or_not_run(lambda f=foot: [offsets(f, p) for p in PLANNERS], 3)]
            for foot in FEET
        ],
    )
    return lines


#: The README summary's tables, in order.
SUMMARY_TABLES = (
    _labels_table,
    _metrics_table,
    _regret_table,
    _offline_table,
    _crossed_table,
    _first_metre_table,
    _difference_table,
    _steps_table,
    _offsets_table,
)


def render_readme_summary(results: dict[str, Any]) -> str:
    """The README's numbers (the block between :data:`README_BEGIN` and :data:`README_END`),
    rendered from merged results, one table per :data:`SUMMARY_TABLES` function; the paper's from
    :mod:`replicate.paper`. A value whose notebook has not run shows "not run"."""
    lines = [
        f"Generated from [`results.json`](figures/{README_PROFILE}/results.json) of the committed "
        f"`{README_PROFILE}` run by `replicate.results` (every `make reproduce` refreshes it); the "
        "paper's numbers come from `replicate.paper`. Every row against the paper: "
        f"[results.md](figures/{README_PROFILE}/results.md).",
        "",
    ]
    for table in SUMMARY_TABLES:
        lines += table(results)
    return "\n".join(lines) + "\n"
