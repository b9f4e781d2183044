"""The walk's measurements say what they name (issue 37): stop causes, the support margin, the
tilt residual of the controller's stance, the loaded stance's slip, and the statistics that count
each walk once and compare falls as rates."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from replicate.sim import causes, steps
from replicate.sim.metrics import walk_digest
from replicate.study.analysis import (
    alpha_d_trend,
    binomial_interval,
    detectable_difference,
    distinct_runs,
    outcome_rates,
)


def test_a_stop_is_put_down_to_the_earliest_event_of_the_steps_before_it():
    events = [
        causes.Event(1.0, "slip", "LF slid 2.5 cm loaded"),  # before the window
        causes.Event(5.0, "support", "centre of mass 1.0 cm inside"),
        causes.Event(5.0, "reach", "RH's target has no IK solution"),  # same time: reach first
        causes.Event(6.0, "collision", "LH's swing touched the terrain"),
    ]
    assert causes.stop_cause("fell: tilt", events, window_start=4.0) == "reach"
    assert causes.stop_cause("fell: tilt", events, window_start=5.5) == "collision"
    assert causes.stop_cause("distance reached", events, window_start=0.0) == ""
    # No event in the window: what the stop itself says, else other.
    assert causes.stop_cause("fell: body on the ground", events, 7.0) == "collision"
    assert causes.stop_cause("stuck: nominal foothold outside the map (x)", [], 0.0) == "reach"
    assert causes.stop_cause("stuck: out of time", [], 0.0) == "other"
    assert "slip at 1.00 s" in causes.stop_detail(events, 0.0, "slip")
    with pytest.raises(ValueError, match="unknown event cause"):
        causes.Event(0.0, "other")


def test_the_support_margin_is_the_distance_to_the_nearest_edge():
    """Against the distances to the three edge lines worked by hand, for both windings."""
    triangle = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert causes.triangle_margin([0.25, 0.25], triangle) == pytest.approx(0.25)
    assert causes.triangle_margin([0.2, 0.1], triangle[::-1]) == pytest.approx(0.1)
    hypotenuse = (1.0 - 0.45 - 0.45) / math.sqrt(2)
    assert causes.triangle_margin([0.45, 0.45], triangle) == pytest.approx(hypotenuse)
    assert causes.triangle_margin([0.5, -0.2], triangle) == pytest.approx(-0.2)


def test_the_tilt_residual_is_taken_against_the_stance_in_use():
    """A log whose base holds each stance's aim plus a known error: the residual of a stance is
    that error, from the end of its shift to the start of the next (not the newest touchdown's
    plane), and the ticks of a shift belong to no hold."""
    stances = pd.DataFrame(
        {
            "after_row": [-1, 0, 1],
            "leg": ["LH", "LF", "RH"],
            "t_start": [0.0, 1.0, 2.0],
            "t_end": [0.5, 1.5, math.nan],  # the walk ended in the third shift
            "roll": np.radians([0.0, 2.0, 4.0]),
            "pitch": np.radians([0.0, -1.0, 0.0]),
        }
    )
    t = np.arange(0.0, 2.6, 0.01)
    roll = np.where(t < 1.0, 0.3, np.where(t < 2.0, 2.0 + 0.7, 9.0))
    pitch = np.where(t < 1.0, 0.0, -1.0)
    roll = np.where((t > 1.0) & (t < 1.5), 40.0, roll)  # the second shift itself: ignored
    log = pd.DataFrame(
        {"t": t, "roll": np.radians(roll), "pitch": np.radians(pitch), "phase": "swing"}
    )
    out = steps.stance_residuals(stances, log)
    np.testing.assert_allclose(out["tilt_residual_deg"].iloc[:2], [0.3, 0.7], atol=1e-9)
    assert math.isnan(out["tilt_residual_deg"].iloc[2])
    rows = steps.stance_measures(3, pd.DataFrame(columns=["row", "slip_m"]), out)
    np.testing.assert_allclose(rows["tilt_residual_deg"].iloc[:1], [0.7], atol=1e-9)
    assert rows["tilt_residual_deg"].iloc[1:].isna().all()  # no stance adopted rows 1 and 2


def _footholds(shift: float) -> pd.DataFrame:
    columns = ["planned_x", "planned_y", "planned_z", "touchdown_x", "touchdown_y", "touchdown_z"]
    values = np.arange(24, dtype=float).reshape(4, 6) / 100 + shift
    return pd.DataFrame(values, columns=columns).assign(map_ms=np.arange(4.0) + shift)


def test_a_walk_is_identified_by_its_footholds_not_its_timings():
    same = _footholds(0.0).assign(map_ms=[9.0, 9.0, 9.0, 9.0])
    assert walk_digest(_footholds(0.0)) == walk_digest(same)
    assert walk_digest(_footholds(0.0)) != walk_digest(_footholds(0.001))


def _study_table() -> pd.DataFrame:
    """A foot's study: cnn at three alpha_d (seed 0 walked alike at 70 and 140), the baseline."""
    rows = []
    for alpha_d in (35.0, 70.0, 140.0):
        for seed in range(4):
            digest = "same" if seed == 0 and alpha_d > 35 else f"{alpha_d}-{seed}"
            rows.append(("cnn", alpha_d, seed, digest, 1.0 + seed + 0.1 * alpha_d / 35))
    rows += [("baseline", 35.0, seed, f"b{seed}", 2.0 + seed) for seed in range(4)]
    table = pd.DataFrame(rows, columns=["planner", "alpha_d", "seed", "walk_digest", "roll"])
    table["foot"] = "ball"
    table["crossed"] = [True] * 11 + [False] + [True] * 3 + [False]
    table["fell"] = ~table["crossed"]
    table["stuck"] = False
    table["stop_cause"] = np.where(table["crossed"], "", "reach")
    return table


def test_identical_walks_are_one_sample_in_the_trend_and_the_detectable_difference():
    table = _study_table()
    assert len(distinct_runs(table)) == len(table) - 1  # the seed-0 walk at 140 is the 70 one
    trend = alpha_d_trend(table, "roll").iloc[0]
    assert trend["runs"] == 11 and trend["duplicates"] == 1
    kept = distinct_runs(table[table["planner"] == "cnn"])
    fit = stats.linregress(np.log2(kept["alpha_d"]), kept["roll"])
    assert trend["slope"] == pytest.approx(fit.slope)
    detectable = detectable_difference(table, "roll").set_index("alpha_d")
    # At 35: cnn's four runs and the baseline's three that crossed (the fourth fell).
    assert detectable.loc[35.0, "runs_per_arm"] == 3
    crossed = table[table["crossed"] & (table["alpha_d"] == 35.0)]
    arms = [g["roll"] for _, g in crossed.groupby("planner")]
    pooled = math.sqrt(
        sum(((a - a.mean()) ** 2).sum() for a in arms) / sum(len(a) - 1 for a in arms)
    )
    assert detectable.loc[35.0, "pooled_sd"] == pytest.approx(pooled)


def test_falls_are_rates_with_exact_binomial_intervals_and_causes():
    rate, low, high = binomial_interval(3, 20)
    ci = stats.binomtest(3, 20).proportion_ci(0.95, method="exact")
    assert (rate, low, high) == pytest.approx((0.15, ci.low, ci.high))
    assert binomial_interval(0, 20)[1] == 0.0 and math.isnan(binomial_interval(0, 0)[0])
    rates = outcome_rates(_study_table()).set_index(["planner", "alpha_d"], drop=False)
    cnn = rates.loc[("cnn", 140.0)]
    assert cnn["fell"] == 1 and cnn["cause_reach"] == 1 and cnn["not_crossed_rate"] == 0.25
    expected = stats.fisher_exact([[1, 3], [1, 3]]).pvalue
    assert cnn["p_vs_baseline"] == pytest.approx(expected)
    base = rates[rates["planner"] == "baseline"].iloc[0]
    assert base["fell"] == 1 and math.isnan(base["p_vs_baseline"])


def _ridge(degrees: float) -> np.ndarray:
    """A roof along x falling by ``degrees`` to both sides (0.01 m cells): each foot stands on a
    side slope of that angle, and the start is the ridge's top (the spawn check needs it)."""
    y = np.arange(-0.6, 0.6 + 1e-9, 0.01)
    return np.repeat((-math.tan(math.radians(degrees)) * np.abs(y))[None], 200, axis=0)


def test_a_sole_on_flat_ground_with_high_friction_does_not_slip():
    """Slip is the loaded stance's sliding at the contacts (issue 37): a flat sole on flat ground
    with mu 2 slides less than 2 mm in every stance (0.2-0.9 mm measured, AMD EPYC)."""
    from replicate.sim import walk

    result = walk.run_walk(
        walk.WalkConfig(
            terrain="flat", foot="flat", planner="baseline", distance=0.3, seed=0, friction=2.0
        )
    )
    assert not result.fell and len(result.slips) >= 6
    assert (result.slips["slip_m"] < 0.002).all(), result.slips
    assert result.summary()["events_slip"] == 0


def test_a_loaded_sole_on_a_slope_steeper_than_atan_mu_slides_the_longer_the_longer_it_stands():
    """On 8 deg side slopes with mu 0.1 (atan 0.1 = 5.7 deg) the four stances of the standing
    start, loaded for 0.4 to 3.4 s, slide farther the longer they last (1.3 to 5.8 cm measured,
    AMD EPYC), and the slides past 2 cm are recorded as slip events."""
    from replicate.sim import walk

    result = walk.run_walk(
        walk.WalkConfig(
            terrain=_ridge(8.0),
            resolution=0.01,
            foot="flat",
            planner="baseline",
            distance=0.3,
            seed=0,
            start_jitter=0.0,
            friction=0.1,
        )
    )
    start = result.slips[result.slips["row"] == -1].sort_values("duration_s")
    assert len(start) == 4 and start["duration_s"].iloc[-1] > 3 * start["duration_s"].iloc[0]
    assert (np.diff(start["slip_m"].to_numpy()) > 0).all(), start
    assert start["slip_m"].iloc[-1] > 0.02 and result.summary()["events_slip"] >= 1


def test_the_base_height_keeps_the_stance_feet_within_reach():
    """free_gait's pose with a reach constraint (``gait.reach_height``): at the standing pose the
    geometric height stands; a base 12 cm too high (a foot near the end of its reach) comes down
    until every stance foot is >= 2 cm inside its workspace, by the smallest change, with x, y
    and the rotation kept; the margins agree with ``workspace_margin`` at the returned pose."""
    from replicate.kinematics.model import LEGS
    from replicate.kinematics.workspace import workspace_margin
    from replicate.sim import gait, walk

    feet = walk.standing_feet()  # base frame at the origin: the world here
    stance, legs = feet[:3], list(LEGS[:3])
    rotation = np.eye(3)
    base, margin = gait.reach_height(np.zeros(3), rotation, stance, legs)
    assert np.array_equal(base, np.zeros(3)) and margin >= gait.REACH_MARGIN

    def worst(position: np.ndarray) -> float:
        return min(
            float(workspace_margin(((f - position) @ rotation)[None], leg)[0])
            for f, leg in zip(stance, legs, strict=True)
        )

    high = np.array([0.05, -0.02, 0.12])
    assert worst(high) < gait.REACH_MARGIN
    base, margin = gait.reach_height(high, rotation, stance, legs)
    assert base[:2].tolist() == high[:2].tolist() and base[2] < high[2]
    assert margin == pytest.approx(worst(base)) and margin >= gait.REACH_MARGIN
    closer = [h for h in high[2] + gait.REACH_OFFSETS if abs(h - high[2]) < abs(base[2] - high[2])]
    assert all(worst(np.array([*high[:2], h])) < gait.REACH_MARGIN for h in closer)


def test_a_swing_that_cannot_lift_as_high_as_asked_takes_the_apex_nearest_to_reach():
    """``gait.reachable_apex`` on a platform walk's case (LF standing 15 cm behind its hip, its
    foothold 28 cm ahead beyond a hump 4.9 cm above it, base frame): no apex down to half the
    clearance above the hump keeps the path 1 cm inside the workspace, so the apex is the one
    whose path comes nearest (the largest smallest margin: the lowest allowed), which the IK
    follows at every point, not the full apex, whose path the IK cannot follow (the
    independent reference: ``inverse_legs`` on the path)."""
    from replicate.kinematics.model import inverse_legs
    from replicate.kinematics.workspace import workspace_margin
    from replicate.sim import gait
    from replicate.sim.robot import BaseState

    start, end = np.array([0.145, 0.155, -0.527]), np.array([0.426, 0.315, -0.479])
    terrain_max, clearance = -0.478, 0.08
    base = BaseState(
        np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3), np.zeros(3)
    )
    apex = gait.swing_apex(start, end, terrain_max, clearance)
    chosen = gait.reachable_apex(start, end, apex, terrain_max, base, "LF", clearance)

    def path(top: float) -> np.ndarray:
        return np.array([gait.swing_point(start, end, top, p) for p in np.linspace(0.1, 0.9, 17)])

    def followed(top: float) -> bool:
        return bool(inverse_legs(np.repeat(path(top)[None], 4, axis=0))[1][0].all())

    floor = terrain_max + gait.SWING_CLEARANCE_KEPT * clearance
    margins = {
        a: float(workspace_margin(path(a), "LF").min())
        for a in np.arange(apex, floor - 1e-9, -0.01)
    }
    assert len(margins) >= 3 and max(margins.values()) < gait.SWING_REACH_MARGIN
    assert chosen == pytest.approx(max(margins, key=margins.get)) and chosen < apex
    assert followed(chosen) and not followed(apex)


def test_a_target_the_base_lag_puts_out_of_reach_is_commanded_in_the_planned_frame():
    """``walk_control.leg_joint_targets``: reachable targets go through the IK as they are; a
    swing target pushed out of reach by its lead falls back to its path; a target out of reach
    in the measured frame (a base lagging its plan) and within it in the planned frame is
    commanded there; one out of reach in both stays failed. Against ``inverse_legs``."""
    from replicate.kinematics.model import inverse_legs
    from replicate.sim import walk
    from replicate.sim.walk_control import leg_joint_targets

    planned = walk.standing_feet()
    q, ok, used = leg_joint_targets(planned, planned)
    assert ok.all() and np.array_equal(used, planned)
    assert np.array_equal(q, inverse_legs(planned)[0])
    local = planned.copy()
    local[0] += [0.0, 0.0, -0.3]  # LF 30 cm below its standing foot: beyond any reach
    local[1] += [0.0, 0.0, -0.02]  # RF a little lower: reachable, kept
    path = planned[2] + [0.02, 0.0, 0.0]
    local[2] += [0.0, 0.0, -0.3]  # LH, the swing leg, its lead out of reach: its path
    q, ok, used = leg_joint_targets(local, planned, swinging=2, path=path)
    assert ok.all()
    assert np.array_equal(used[[1, 3]], local[[1, 3]]) and np.array_equal(used[2], path)
    assert np.array_equal(used[0], planned[0])
    assert np.allclose(q, inverse_legs(used)[0])
    local[3] += [0.0, 0.0, -0.3]  # RH out of reach in both frames: failed
    beyond = planned.copy()
    beyond[3] += [0.0, 0.0, -0.3]
    q, ok, used = leg_joint_targets(local, beyond, swinging=2, path=path)
    assert ok.tolist() == [True, True, True, False] and np.isnan(q[3]).all()


def test_runs_with_any_ik_failure_are_a_rate_with_its_exact_interval():
    """Issue 37's reach criterion: per arm, the runs with any IK failure (a NaN count is none)."""
    table = _study_table()
    table["ik_failures"] = 0.0
    table.loc[(table["planner"] == "cnn") & (table["alpha_d"] == 35.0), "ik_failures"] = [
        3,
        0,
        1,
        np.nan,
    ]
    rates = outcome_rates(table).set_index(["planner", "alpha_d"], drop=False)
    cnn = rates.loc[("cnn", 35.0)]
    assert cnn["ik_failed"] == 2
    assert (cnn["ik_failed_rate"], cnn["ik_failed_low"], cnn["ik_failed_high"]) == pytest.approx(
        binomial_interval(2, 4)
    )
    assert rates[rates["planner"] == "baseline"].iloc[0]["ik_failed"] == 0
    assert "ik_failed" not in outcome_rates(_study_table())  # a table without the count
