"""How much of the exact oracle's cost map the CNN reproduces, where the choice is made (issue 38).

Eq. 1 picks the cell of the smallest ``J(p) + alpha_d |p - p_n|``: a cost map whose values spread
less than the oracle's near the nominal loses to eq. 2's distance term, even where its ranking
of the cells is right. Two measures per map, both on the cost as the selection sees it (the
fractional class index after the 5 x 5 moving average, :func:`replicate.cost.foothold_total`
with ``alpha_d = 0``), over the cells both maps deem feasible:

- the **spread** within ``r`` of the nominal (5 and 10 cm: :data:`RADII`): the standard deviation
  of each map's cost over those cells, and the CNN's over the oracle's (``spread_ratio_5cm``:
  1 = the oracle's contrast, 0.5 = half of it);
- the **slope** of the least-squares line of the CNN's cost on the oracle's over the whole map's
  common cells (1: the CNN's cost moves as the oracle's; below 1: compressed).

:func:`realised_share` is the planners' view of the same question: the share of the oracle's
``J_e`` gain over the baseline that the CNN's choices realise, ``mean(b - c) / mean(b - o)``
over paired maps, with a bootstrap interval over the maps.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from replicate.cost import (
    SMOOTHING,
    CostNormalisers,
    NoFeasibleFoothold,
    argmin_cell,
    foothold_total,
    plan_or_fallback,
    terrain_cost,
)
from replicate.foot import FootShape

__all__ = [
    "MOVED",
    "RADII",
    "bootstrap_interval",
    "compare_on_maps",
    "contrast_summary",
    "contrast_table",
    "map_contrast",
    "realised_share",
    "reference_plans",
    "summarise_comparison",
]

#: [m] the discs around the nominal the spread is measured in.
RADII = (0.05, 0.10)
#: [m] a choice this far from the nominal counts as moved (README's "share moved > 3 cm").
MOVED = 0.03
#: Bootstrap resamples of every interval here (seeded: the same bytes on every rerun).
RESAMPLES = 2000


def _label(radius: float) -> str:
    return f"{round(radius * 100):d}cm"


def map_contrast(
    network: np.ndarray,
    oracle: np.ndarray,
    nominal: tuple[int, int],
    resolution: float = 0.02,
    smoothing: int = SMOOTHING,
    radii: Sequence[float] = RADII,
) -> dict[str, float]:
    """The spreads and the slope of one map pair (module docstring); NaN where fewer than two
    common feasible cells lie within a disc, or the oracle's cost is constant over them."""
    a = foothold_total(network, nominal, 0.0, resolution, smoothing)
    b = foothold_total(oracle, nominal, 0.0, resolution, smoothing)
    common = np.isfinite(a) & np.isfinite(b)
    i, j = np.indices(a.shape)
    distance = np.hypot(i - nominal[0], j - nominal[1]) * resolution
    out: dict[str, float] = {"cells": float(common.sum())}
    for r in radii:
        within = common & (distance <= r + 1e-9)
        if within.sum() >= 2:
            sa, sb = float(a[within].std()), float(b[within].std())
        else:
            sa = sb = float("nan")
        key = _label(r)
        out[f"spread_cnn_{key}"] = sa
        out[f"spread_oracle_{key}"] = sb
        out[f"spread_ratio_{key}"] = sa / sb if sb > 0 else float("nan")
    x, y = b[common], a[common]
    var = float(np.var(x)) if x.size >= 2 else 0.0
    out["slope"] = float(np.mean((x - x.mean()) * (y - y.mean())) / var) if var > 0 else np.nan
    return out


def contrast_table(
    network: np.ndarray,
    oracle: np.ndarray,
    nominals: Sequence[tuple[int, int]] | tuple[int, int],
    resolution: float = 0.02,
    smoothing: int = SMOOTHING,
    radii: Sequence[float] = RADII,
) -> pd.DataFrame:
    """:func:`map_contrast` of every pair of ``network`` and ``oracle`` cost maps ``(N, H, W)``
    (LF frame or each in its leg's, alike), around one nominal cell or one per map."""
    network, oracle = np.asarray(network), np.asarray(oracle)
    if network.shape != oracle.shape or network.ndim != 3:
        raise ValueError(f"cost maps (N, H, W) of one shape, got {network.shape}, {oracle.shape}")
    if len(nominals) == 2 and np.ndim(nominals[0]) == 0:
        nominals = [tuple(nominals)] * len(network)
    if len(nominals) != len(network):
        raise ValueError(f"{len(network)} maps but {len(nominals)} nominals")
    rows = [
        map_contrast(a, b, tuple(int(v) for v in n), resolution, smoothing, radii)
        for a, b, n in zip(network, oracle, nominals, strict=True)
    ]
    return pd.DataFrame(rows)


def bootstrap_interval(
    values: np.ndarray,
    statistic=np.median,
    confidence: float = 0.95,
    resamples: int = RESAMPLES,
    seed: int = 0,
) -> tuple[float, float, float]:
    """``statistic`` of the finite ``values`` and its percentile bootstrap interval (seeded);
    NaNs when there are none."""
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    if not values.size:
        return (float("nan"),) * 3
    rng = np.random.default_rng(seed)
    draws = values[rng.integers(0, values.size, (resamples, values.size))]
    stats = statistic(draws, axis=1)
    tail = (1 - confidence) / 2 * 100
    lo, hi = np.percentile(stats, [tail, 100 - tail])
    return float(statistic(values)), float(lo), float(hi)


def contrast_summary(table: pd.DataFrame, by: str = "foot") -> dict[str, dict[str, list[float]]]:
    """Per group of ``by``: the median of every spread ratio and of the slope over its maps,
    each ``[median, low, high]`` with its 95 % bootstrap interval, and the maps."""
    out: dict[str, dict[str, list[float]]] = {}
    columns = [c for c in table if c.startswith("spread_ratio_") or c == "slope"]
    for name, group in table.groupby(by, sort=False):
        out[str(name)] = {c: list(bootstrap_interval(group[c].to_numpy())) for c in columns}
        out[str(name)]["maps"] = [float(len(group))] * 3
    return out


def realised_share(
    cnn: np.ndarray, oracle: np.ndarray, baseline: np.ndarray, seed: int = 0
) -> tuple[float, float, float]:
    """The share of the oracle's gain over the baseline that the CNN realises, ``mean(b - c) /
    mean(b - o)`` over the maps where all three are finite (paired: each planner's ``J_e`` at its
    own choice on the same map), with its 95 % bootstrap interval over the maps; NaNs when the
    oracle gains nothing on average."""
    c, o, b = (np.asarray(v, dtype=np.float64) for v in (cnn, oracle, baseline))
    if not c.shape == o.shape == b.shape:
        raise ValueError(f"paired arrays of one shape, got {c.shape}, {o.shape}, {b.shape}")
    keep = np.isfinite(c) & np.isfinite(o) & np.isfinite(b)
    gain_c, gain_o = b[keep] - c[keep], b[keep] - o[keep]  # inf - inf never formed
    if not gain_o.size or gain_o.mean() <= 0:
        return (float("nan"),) * 3
    rng = np.random.default_rng(seed)
    index = rng.integers(0, gain_o.size, (RESAMPLES, gain_o.size))
    num, den = gain_c[index].mean(axis=1), gain_o[index].mean(axis=1)
    ratios = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)
    lo, hi = np.nanpercentile(ratios, [2.5, 97.5])
    return float(gain_c.mean() / gain_o.mean()), float(lo), float(hi)


def reference_plans(
    oracle,
    baseline,
    maps: np.ndarray,
    nominals: Sequence[tuple[int, int]],
    legs: Sequence[str],
    foot: FootShape,
    normalisers: CostNormalisers,
    resolution: float = 0.02,
) -> list[tuple[np.ndarray, np.ndarray, object, object]]:
    """What :func:`compare_on_maps` needs of the oracle and the baseline, per map: ``J_e``
    (eq. 6 on ``normalisers``), the oracle's eq. 1 total, the oracle's and the baseline's
    choices. Computed once, it serves every CNN scored on the same maps."""
    out = []
    for elevation, nominal, leg in zip(maps, nominals, legs, strict=True):
        nominal = (int(nominal[0]), int(nominal[1]))
        out.append(
            (
                terrain_cost(elevation, foot, resolution, normalisers=normalisers),
                oracle.total_map(elevation, nominal, foot, leg),
                plan_or_fallback(oracle, elevation, nominal, foot, leg),
                plan_or_fallback(baseline, elevation, nominal, foot, leg),
            )
        )
    return out


def compare_on_maps(
    cnn,
    oracle,
    baseline,
    maps: np.ndarray,
    nominals: Sequence[tuple[int, int]],
    legs: Sequence[str],
    foot: FootShape,
    normalisers: CostNormalisers,
    resolution: float = 0.02,
    reference: list | None = None,
) -> pd.DataFrame:
    """The three planners on the same maps ``(N, H, W)`` (each in its leg's frame, hip-relative
    heights, NaN = missing), one row per map: ``J_e`` (eq. 6, on ``normalisers``, the labels')
    at each planner's choice (``je_cnn``, ``je_oracle``, ``je_baseline``; ``inf`` where the
    footprint touches a missing cell, where the choice is the fallback of a map without a
    feasible cell, or where the exact oracle deems the chosen cell infeasible), each choice's
    distance from the nominal [m] (``moved_<planner>_m``), the CNN's regret on the oracle's
    eq. 1 total (``regret``, classes), :func:`map_contrast` of the CNN's cost map against
    the oracle's, and ``je_cnn_matched``: ``J_e`` at the cell the CNN would choose were its cost
    map stretched to the oracle's spread within 10 cm on that map (a diagnostic of how much of
    the gap is contrast; it uses the oracle's number, so it is no planner). ``reference``: the
    maps' :func:`reference_plans`, when computed before (for several CNNs on the same maps)."""
    maps = np.asarray(maps, dtype=np.float32)
    nominals = [tuple(int(v) for v in n) for n in nominals]
    if not len(maps) == len(nominals) == len(legs):
        raise ValueError(f"{len(maps)} maps, {len(nominals)} nominals and {len(legs)} legs")
    try:  # one network pass over the batch
        cnn_choices = cnn.plan_many(list(maps), nominals, foot, list(legs))
    except NoFeasibleFoothold:  # some map has no feasible cell: plan them one by one
        cnn_choices = [
            plan_or_fallback(cnn, e, n, foot, leg)
            for e, n, leg in zip(maps, nominals, legs, strict=True)
        ]
    if reference is None:
        reference = reference_plans(
            oracle, baseline, maps, nominals, legs, foot, normalisers, resolution
        )
    if len(reference) != len(maps):
        raise ValueError(f"{len(maps)} maps but a reference of {len(reference)}")
    rows = []
    for k, nominal in enumerate(nominals):
        j_e, total, oracle_choice, baseline_choice = reference[k]
        choices = {"cnn": cnn_choices[k], "oracle": oracle_choice, "baseline": baseline_choice}
        row: dict[str, float] = {}
        feasible = np.isfinite(choices["oracle"].cost_map)  # the exact oracle's feasibility
        for name, choice in choices.items():
            # J_e only where the choice is a foothold: inf at a fallback or an infeasible cell
            valid = choice.feasible and bool(feasible[choice.index])
            row[f"je_{name}"] = float(j_e[choice.index]) if valid else np.inf
            gap = np.hypot(*np.subtract(choice.index, nominal)) * resolution
            row[f"moved_{name}_m"] = float(gap)
        best = np.min(total) if np.isfinite(total).any() else np.nan
        row["regret"] = float(total[cnn_choices[k].index] - best)
        row |= map_contrast(
            cnn_choices[k].cost_map, choices["oracle"].cost_map, nominal, resolution, cnn.smoothing
        )
        # A diagnostic, not a planner: the CNN's cost map stretched to the oracle's spread
        # within 10 cm on this map (the oracle's own number), the distance term unchanged.
        ratio, cell = row["spread_ratio_10cm"], None
        if np.isfinite(ratio) and ratio > 0:
            stretched = cnn_choices[k].cost_map / ratio
            cell = argmin_cell(
                foothold_total(stretched, nominal, cnn.alpha_d, resolution, cnn.smoothing)
            )
        valid = cell is not None and bool(feasible[cell])
        row["je_cnn_matched"] = float(j_e[cell]) if valid else np.inf
        rows.append(row)
    return pd.DataFrame(rows)


def summarise_comparison(table: pd.DataFrame) -> dict[str, object]:
    """One set of maps' numbers from :func:`compare_on_maps`: the mean ``J_e`` at each
    planner's choice (over its valid choices), the share of the oracle's gain the CNN realises
    (:func:`realised_share`, ``[share, low, high]``; ``realised_share_matched``: the same of
    the contrast-matched diagnostic), the CNN's mean regret over its choices
    the oracle deems feasible and the share it does not, the shares of choices moved more than
    :data:`MOVED`, and the median spread ratios and slope with their 95 % bootstrap intervals."""

    def mean(column: str) -> float:
        values = table[column].to_numpy(dtype=np.float64)
        values = values[np.isfinite(values)]
        return float(values.mean()) if values.size else float("nan")

    regret = table["regret"].to_numpy(dtype=np.float64)
    finite = np.isfinite(regret)
    out: dict[str, object] = {"maps": len(table)}
    out |= {f"je_{p}": mean(f"je_{p}") for p in ("cnn", "oracle", "baseline")}
    out["realised_share"] = list(
        realised_share(table["je_cnn"], table["je_oracle"], table["je_baseline"])
    )
    out["realised_share_matched"] = list(
        realised_share(table["je_cnn_matched"], table["je_oracle"], table["je_baseline"])
    )
    out["regret_mean"] = float(regret[finite].mean()) if finite.any() else float("nan")
    out["regret_infeasible_share"] = float((~finite).mean()) if len(regret) else float("nan")
    for p in ("cnn", "oracle", "baseline"):
        out[f"moved_share_{p}"] = float((table[f"moved_{p}_m"] > MOVED).mean())
    for column in [c for c in table if c.startswith("spread_ratio_")] + ["slope"]:
        out[column] = list(bootstrap_interval(table[column].to_numpy()))
    return out
