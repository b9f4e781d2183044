"""J_e against grip (replicate.contact.survey) and the grip study's analysis
(replicate.study.grip), issue 41 items 4 and 5: the draw, the measures on cases whose answer is
known, the statistics against SciPy, and the survey's resumption."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from replicate.contact.bench import HALF_EXTENT, footprint_centre
from replicate.contact.survey import (
    SURVEY_FEET,
    SurveyCell,
    _Task,
    interior_cells,
    j_e_levels,
    rank_correlations,
    run_survey,
    stratified_draw,
)
from replicate.foot import BALL, FootShape, unseen_feet
from replicate.labels import LabelSpec
from replicate.maps import grid
from replicate.planner import OraclePlanner
from replicate.sim.steps import cell_measures
from replicate.sim.world import Heightfield
from replicate.study.grip import (
    TILT_MEASURES,
    arm_measures,
    partial_spearman,
    planner_differences,
    slip_given_slope,
    touchdown_slopes,
)


def test_the_survey_covers_the_walk_feet_and_five_model_soles_two_of_them_unseen():
    walk = [f for f in SURVEY_FEET if isinstance(f, str)]
    model = [f for f in SURVEY_FEET if isinstance(f, FootShape)]
    assert walk == ["ball", "flat", "soft"] and len(model) == 5
    unseen = {(f.cp, f.cr) for f in unseen_feet()}
    assert sum((f.cp, f.cr) in unseen for f in model) == 2


def test_the_draw_is_stratified_over_levels_and_takes_all_when_short():
    rng = np.random.default_rng(0)
    # 1000 cells crowded at low levels, 10 in the top bin, NaN elsewhere
    levels = np.concatenate([rng.uniform(0, 30, 1000), rng.uniform(230, 254, 10), [np.nan] * 5])
    chosen = stratified_draw(levels, 40, np.random.default_rng(1))
    assert len(chosen) == len(set(chosen)) == 40 and np.isfinite(levels[chosen]).all()
    assert (levels[chosen] >= 230).sum() == 10  # the sparse top bin gives all it has
    assert (levels[chosen] < 30).sum() == 30
    np.testing.assert_array_equal(stratified_draw(levels, 5000, rng), np.arange(1010))


def test_interior_cells_keep_the_bench_terrain_inside_the_patch():
    shape, resolution = (40, 40), 0.02
    inside = interior_cells(shape, BALL, resolution)
    assert inside.any() and not inside.all()
    half = (shape[0] - 1) * resolution / 2
    for i, j in [(i, j) for i in range(40) for j in range(40)][::37]:
        x, y = footprint_centre((i, j), shape, resolution, BALL)
        fits = abs(x) + HALF_EXTENT[0] <= half + 1e-9 and abs(y) + HALF_EXTENT[1] <= half + 1e-9
        assert inside[i, j] == fits


def test_j_e_levels_are_the_walks_per_step_yardstick():
    """The survey's J_e is cell_measures' (the walks' per-step measure) at every cell."""
    rng = np.random.default_rng(3)
    x, y = grid((40, 40), 0.02)
    patch = -0.5 + 0.05 * np.sin(7 * x) * np.cos(5 * y) + 0.002 * rng.normal(size=x.shape)
    oracle = OraclePlanner(LabelSpec())
    foot = FootShape(-1.2, 2.4)
    levels = j_e_levels(patch, foot, oracle.spec, 0.02)
    cells = [(20, 20), (12, 30), (27, 9)]
    offsets = [(float(x[c]), float(y[c])) for c in cells]
    expected = [m[0] for m in cell_measures(oracle, patch, "LF", foot, offsets)]
    np.testing.assert_allclose([levels[c] for c in cells], expected, rtol=1e-12)


def test_rank_correlations_match_scipy_and_rank_a_held_cap_highest():
    rng = np.random.default_rng(0)
    j_e = rng.uniform(0, 200, 60)
    slide = 2.0 - j_e / 100 + rng.normal(0, 0.3, 60)
    slide[:3] = np.inf  # held the cap: the largest grip
    table = pd.DataFrame(
        {
            "foot": "flat",
            "engine": "pybullet",
            "mu": 0.8,
            "j_e": j_e,
            "cnn_class": j_e / 15,
            "slide_ratio": slide,
            "tip_moment_nm": 5.0 - j_e / 50,
        }
    )
    out = rank_correlations(table).set_index(["cost", "grip"])
    ranked = np.where(np.isinf(slide), 1e300, slide)
    expected = stats.spearmanr(j_e, ranked).statistic
    row = out.loc[("j_e", "slide_ratio")]
    assert row.rho == pytest.approx(expected, abs=1e-12) and row.cells == 60
    assert row.rho_low < row.rho < row.rho_high < 0
    assert out.loc[("j_e", "tip_moment_nm")].rho == pytest.approx(-1.0)
    assert out.loc[("j_e", "tip_moment_nm")].rho_low == pytest.approx(-1.0)


def test_touchdown_slope_of_a_plane_is_its_inclination():
    r = 0.01
    x = np.arange(200) * r
    for degrees in (0.0, 10.0, 30.0):
        heights = np.tan(np.radians(degrees)) * (0.6 * x[:, None] + 0.8 * x[None, :])
        field = Heightfield(heights, r, (0.0, 0.0))
        slopes = touchdown_slopes(field, np.array([0.5, 1.2]), np.array([0.7, 0.3]))
        np.testing.assert_allclose(slopes, degrees, atol=1e-9)


def test_partial_spearman_removes_what_the_slope_explains():
    rng = np.random.default_rng(0)
    slope = rng.uniform(0, 30, 2000)
    slip = slope + rng.normal(0, 3, 2000)
    j_e = slope + rng.normal(0, 3, 2000)  # related to slip only through the slope
    assert stats.spearmanr(slip, j_e).statistic > 0.8
    assert abs(partial_spearman(slip, j_e, slope)) < 0.06
    j_e2 = slope + slip  # related through the slip too
    assert partial_spearman(slip, j_e2, slope) > 0.5
    assert math.isnan(partial_spearman([1, 2, 3], [3, 2, 1], [1, 1, 1]))


def _table(planner: str, roll: list[float], mu: float = 0.4) -> pd.DataFrame:
    n = len(roll)
    return pd.DataFrame(
        {
            "stem": [f"ball_{planner}_{k:02d}_mu{mu:g}" for k in range(n)],
            "foot": "ball",
            "planner": planner,
            "seed": range(n),
            "friction": mu,
            "terrain": "platform",
            "max_abs_roll_deg": roll,
            "max_abs_pitch_deg": roll,
            "max_abs_roll_deg_raw": roll,
            "max_abs_pitch_deg_raw": roll,
            "step_slip_m": 0.01,
            "fell": [False] * n,
            "stuck": [False] * n,
        }
    )


def test_planner_differences_are_welch_intervals_per_friction_and_foot():
    table = pd.concat([_table("baseline", [4.0, 5.0, 6.0, 5.0]), _table("cnn", [3.0, 4.0, 3.5])])
    out = planner_differences(table)
    row = out[out.measure == "max_abs_roll_deg"].iloc[0]
    assert (row.friction, row.foot, row.planner, row.runs, row.baseline_runs) == (
        0.4,
        "ball",
        "cnn",
        3,
        4,
    )
    assert row.difference == pytest.approx(3.5 - 5.0)
    welch = stats.ttest_ind([3.0, 4.0, 3.5], [4.0, 5.0, 6.0, 5.0], equal_var=False)
    half = row.high - row.difference
    se = abs(row.difference) / abs(welch.statistic)
    assert half == pytest.approx(stats.t.ppf(0.975, welch.df) * se)


def test_tilt_differences_take_the_runs_that_did_not_fall_and_falls_stay_a_share_of_all():
    """A fall's max tilt is the fall's: the tilt differences use the runs that neither fell nor
    got stuck, the slip and the share that fell use every run."""
    base = _table("baseline", [4.0, 5.0, 6.0, 40.0, 30.0])
    base["fell"] = [False, False, False, True, False]
    base["stuck"] = [False, False, False, False, True]
    cnn = _table("cnn", [3.0, 4.0, 3.5])
    out = planner_differences(pd.concat([base, cnn])).set_index("measure")
    for measure in TILT_MEASURES:
        assert out.loc[measure, "difference"] == pytest.approx(3.5 - 5.0)
        assert (out.loc[measure, "runs"], out.loc[measure, "baseline_runs"]) == (3, 3)
    assert out.loc["fell_share", "difference"] == pytest.approx(-0.2)
    assert (out.loc["step_slip_m", "runs"], out.loc["step_slip_m", "baseline_runs"]) == (3, 5)


def test_slip_given_slope_bootstraps_whole_runs():
    rng = np.random.default_rng(1)
    parts = []
    for run in range(6):
        slope = rng.uniform(0, 20, 40)
        parts.append(
            pd.DataFrame(
                {
                    "stem": f"r{run}",
                    "friction": 0.3,
                    "foot": "soft",
                    "planner": "oracle",
                    "slip_m": 0.001 * slope + rng.normal(0, 0.002, 40),
                    "j_e_touchdown": rng.uniform(0, 100, 40),
                    "slope_deg": slope,
                }
            )
        )
    row = slip_given_slope(pd.concat(parts, ignore_index=True), resamples=200).iloc[0]
    assert (row.runs, row.steps) == (6, 240)
    assert row.slope_rho > 0.8
    assert row.partial_rho_low < 0 < row.partial_rho_high  # J_e is unrelated here


def test_the_survey_resumes_from_its_table_and_benches_only_what_is_missing(tmp_path):
    patch = np.full((40, 40), -0.5)
    cells = [
        SurveyCell("flat", "test", 0, 20, 20, 1.0, 0.5),
        SurveyCell("flat", "test", 0, 22, 20, 2.0, 0.6),
    ]
    tasks = [_Task(c, "pybullet", 0.8, patch, None) for c in cells]
    path = tmp_path / "grip_cells.csv"
    first = run_survey(tasks[:1], path, workers=1, progress=False)
    assert len(first) == 1 and first.slide_ratio.iloc[0] == pytest.approx(0.8, rel=0.05)
    calls = []

    def fake(task):
        calls.append(task.key)
        return {**task.cell.__dict__, "engine": task.engine, "mu": task.mu, "slide_ratio": 0.1}

    def submit(todo, done) -> None:  # an executor that benches nothing: it only counts
        for task in todo:
            done(task, fake(task))

    both = run_survey(tasks, path, progress=False, submit=submit)
    assert calls == [tasks[1].key] and len(both) == 2
    again = run_survey(tasks, path, progress=False, submit=submit)
    assert calls == [tasks[1].key] and again.equals(both)


def test_arm_measures_are_means_with_t_intervals_per_terrain_friction_foot_and_planner():
    table = pd.concat(
        [
            _table("baseline", [4.0, 5.0, 6.0]),
            _table("baseline", [1.0, 2.0], mu=0.3).assign(terrain="flat"),
        ]
    )
    out = arm_measures(table).set_index(["terrain", "friction"])
    platform = out.loc[("platform", 0.4)]
    assert (platform.runs, platform.max_abs_roll_deg) == (3, pytest.approx(5.0))
    half = stats.t.ppf(0.975, 2) * 1.0 / math.sqrt(3)
    assert platform.max_abs_roll_deg_high == pytest.approx(5.0 + half)
    flat = out.loc[("flat", 0.3)]
    assert (flat.runs, flat.max_abs_roll_deg, flat.fell_share) == (2, 1.5, 0.0)


def test_the_survey_rows_show_the_engines_and_mu_the_survey_ran():
    """results.md's J_e-grip rows name each (engine, mu) the survey ran, engines in the bench's
    order and mu from high to low, and no other: a one-mu survey (the smoke profile's) shows no
    'not run' column; a grip the same at every cell (no rho) says so; no survey at all reads
    'not run'."""
    from replicate.results.grip import GRIP_ROWS

    render = next(row[2] for row in GRIP_ROWS if row[0].startswith("J_e against slide ratio, ball"))
    row = {"foot": "ball", "cost": "j_e", "grip": "slide_ratio", "cells": 9}
    one_mu = [
        {**row, "engine": e, "mu": 0.4, "rho": -0.5, "rho_low": -0.9, "rho_high": 0.1}
        for e in ("mujoco", "pybullet")
    ]
    assert render(one_mu) == (
        "pybullet 0.4: -0.50 [-0.90, +0.10]; mujoco 0.4: -0.50 [-0.90, +0.10]"
    )
    two_mu = [*one_mu, {**one_mu[0], "mu": 0.8, "rho": float("nan")}]
    assert render(two_mu).startswith("pybullet 0.4: -0.50")
    assert "mujoco 0.8: n/a (9 cells, constant)" in render(two_mu)
    assert render(two_mu).index("mujoco 0.8") < render(two_mu).index("mujoco 0.4")
    assert render([]) == "not run"
