"""Bad input to a walk gets a ValueError that names the problem, before or as it happens."""

from __future__ import annotations

import math

import numpy as np
import pytest

from replicate.planner import FootholdChoice
from replicate.sim import walk
from replicate.sim.world import USER_START, as_heightfield

RES = 0.02


def _user_flat() -> np.ndarray:
    """A flat user array, 3 m x 1.6 m at 2 cm (the base starts 0.7 m from its low-x edge)."""
    return np.zeros((150, 80))


def test_walk_config_rejects_bad_numbers():
    bad = {
        "max_time": [-1.0, 0.0, math.nan, math.inf, "10"],
        "resolution": [-0.02, 0.0, math.nan, math.inf],
        "distance": [0.0, math.nan, math.inf],
        "speed": [-0.05, math.nan],
        "swing_duration": [0.0],
        "clearance": [-0.01, math.nan],
        "log_period": [0.0, math.inf],
        "map_noise": [-0.001, math.nan],
        "start_jitter": [-0.01, math.inf],
        "map_dropout": [-0.1, 1.0, math.nan],
        "seed": [-1, 1.5, True],
        "terrain_seed": [-3],
        "alpha_d": [-1.0, math.nan, math.inf],
    }
    for name, values in bad.items():
        for value in values:
            with pytest.raises(ValueError, match=name):
                walk.WalkConfig(terrain="flat", planner="baseline", **{name: value})
    # The user's case: a negative resolution is named as such, not as a too-small heightfield.
    with pytest.raises(ValueError, match="resolution must be a positive number"):
        walk.WalkConfig(terrain=_user_flat(), resolution=-RES, planner="baseline")
    ok = walk.WalkConfig(terrain="flat", planner="baseline", max_time=None, resolution=None)
    assert ok.time_limit == pytest.approx(4.0 * 3.0 / 0.05 + 20.0)
    assert walk.WalkConfig(max_time=5, map_noise=0, start_jitter=0.0, seed=np.int64(2)).max_time


def test_terrain_cutting_into_the_spawn_pose_is_refused_before_the_walk():
    h = _user_flat()
    # A 10 cm block under the LF foot (world x 0.36 m, y 0.25 m; the base starts at (0, 0)).
    i = round((0.36 + USER_START) / RES)
    j = round((0.25 + (h.shape[1] - 1) * RES / 2) / RES)
    h[i - 3 : i + 4, j - 3 : j + 4] = 0.10
    config = walk.WalkConfig(terrain=h, resolution=RES, planner="baseline", distance=0.3)
    with pytest.raises(ValueError, match="cuts into the robot's spawn pose") as err:
        walk.run_walk(config)  # refused before PyBullet: no fall, no simulated time
    assert "0.100 m" in str(err.value)
    walk.check_spawn(as_heightfield(_user_flat(), RES), np.zeros(2))  # flat: the soles clear it
    # A raised start area also counts: 2 cm under the hind feet only.
    h = _user_flat()
    h[: round((USER_START - 0.2) / RES)] = 0.02
    with pytest.raises(ValueError, match="spawn pose"):
        walk.check_spawn(as_heightfield(h, RES), np.zeros(2))


class NanPlanner:
    """A custom planner whose answer has a NaN position."""

    def plan(self, elevation, nominal, foot, leg="LF"):
        cost = np.zeros(elevation.shape)
        return FootholdChoice(tuple(nominal), (math.nan, math.nan, math.nan), 0.0, cost, True)


def test_a_custom_planners_invalid_foothold_is_a_value_error_naming_it():
    config = walk.WalkConfig(terrain="flat", planner=NanPlanner(), distance=0.3, start_jitter=0.0)
    with pytest.raises(ValueError, match=r"planner NanPlanner .*not finite"):
        walk.run_walk(config)
    # The other checks, on one map: the index, the position's type, extent and height.
    h = np.full((40, 40), -0.54)
    h[5, 5] = np.nan
    planner, cost = NanPlanner(), np.zeros((40, 40))

    def check(index, position):
        walk.check_choice(FootholdChoice(index, position, 0.0, cost, True), h, RES, planner)

    check((20, 20), (0.01, 0.01, -0.54))  # fine
    check((5, 5), (-0.29, -0.29, math.nan))  # NaN height on a missing cell: the fallback's
    cases = {
        "outside the 40 x 40 map": ((40, 3), (0.0, 0.0, -0.54)),
        "not a pair of integer cells": ((math.nan, 3), (0.0, 0.0, -0.54)),
        "not \\(x, y, z\\)": ((3, 3), (0.0, 0.0)),
        "non-finite height": ((3, 3), (0.0, 0.0, math.inf)),
        "lies outside the map": ((3, 3), (2.0, 0.0, -0.54)),
    }
    for message, (index, position) in cases.items():
        with pytest.raises(ValueError, match=f"NanPlanner.*{message}"):
            check(index, position)
    with pytest.raises(ValueError, match="not a FootholdChoice"):
        walk.check_choice(None, h, RES, planner)


def test_the_alpha_d_sweep_is_parsed_and_bad_values_named():
    from replicate.profiles import get_profile
    from replicate.sim.experiment import sweep_conditions, sweep_values

    cfg = get_profile("smoke", platform_alpha_d_sweep="2.2, 35,70", platform_sweep_seeds=2)
    assert sweep_values(cfg) == [2.2, 70.0]  # the primary value (35) is the main runs'
    runs = sweep_conditions(cfg)
    assert {c.planner for c in runs} == {"cnn"}  # the baseline has no distance term
    assert len(runs) == 2 * 2 * 3 and {c.stem for c in runs} >= {"ball_cnn_01_ad70"}
    for bad in ("fast", "1,-2"):
        with pytest.raises(ValueError, match="platform_alpha_d_sweep"):
            sweep_values(get_profile("smoke", platform_alpha_d_sweep=bad))


def test_the_friction_study_is_parsed_and_bad_values_named():
    from dataclasses import replace

    from replicate.profiles import DEFAULT
    from replicate.sim.experiment import Condition, friction_conditions, friction_values

    cfg = replace(DEFAULT, platform_friction_sweep="0.3, 0.8,0.4", platform_seeds=2)
    assert friction_values(cfg) == [0.3, 0.4]  # the primary 0.8 is notebook 06's own runs
    runs = friction_conditions(cfg)
    assert len(runs) == 2 * 2 * 9 and {r.friction for r in runs} == {0.3, 0.4}
    with pytest.raises(ValueError, match="comma-separated"):
        friction_values(replace(DEFAULT, platform_friction_sweep="0.3,low"))
    with pytest.raises(ValueError, match="> 0"):
        friction_values(replace(DEFAULT, platform_friction_sweep="0.3,0"))
    with pytest.raises(ValueError, match="unknown terrain"):
        Condition("ball", "baseline", 0, terrain="ice")
