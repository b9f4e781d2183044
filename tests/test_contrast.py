"""The CNN's cost-map contrast against the oracle's (issue 38), on cases whose answer is known:
a map against itself, against half of itself, the realised share of known gains, and the three
planners compared on the same maps."""

from __future__ import annotations

import numpy as np
import pytest

from replicate.contrast import (
    bootstrap_interval,
    compare_on_maps,
    contrast_summary,
    contrast_table,
    map_contrast,
    realised_share,
    reference_plans,
)
from replicate.cost import CostNormalisers
from replicate.foot import get_foot
from replicate.planner import BaselinePlanner, OraclePlanner
from replicate.terrain import example_patch


def test_a_map_against_itself_and_against_half_of_itself(rng):
    oracle = rng.uniform(0, 10, (40, 40))
    oracle[3, 4] = np.inf
    same = map_contrast(oracle, oracle, (20, 20))
    assert same["spread_ratio_5cm"] == pytest.approx(1.0)
    assert same["spread_ratio_10cm"] == pytest.approx(1.0)
    assert same["slope"] == pytest.approx(1.0)
    half = map_contrast(0.5 * oracle + 3.0, oracle, (20, 20))
    assert half["spread_ratio_5cm"] == pytest.approx(0.5)
    assert half["slope"] == pytest.approx(0.5)
    flat = map_contrast(np.full((40, 40), 2.0), oracle, (20, 20))
    assert flat["spread_ratio_10cm"] == pytest.approx(0.0) and flat["slope"] == pytest.approx(0.0)
    # the 5 cm disc around (20, 20) holds the 21 cells within 2.5 cells
    table = contrast_table(np.stack([oracle, 0.5 * oracle]), np.stack([oracle, oracle]), (20, 20))
    np.testing.assert_allclose(table["spread_ratio_5cm"], [1.0, 0.5])
    table["foot"] = ["ball", "ball"]
    summary = contrast_summary(table)
    assert summary["ball"]["spread_ratio_5cm"][0] == pytest.approx(0.75)


def test_no_common_cell_gives_nan():
    out = map_contrast(np.full((40, 40), np.inf), np.zeros((40, 40)), (20, 20))
    assert np.isnan(out["spread_ratio_5cm"]) and np.isnan(out["slope"]) and out["cells"] == 0


def test_realised_share_of_known_gains(rng):
    baseline = rng.uniform(5, 6, 400)
    share, lo, hi = realised_share(baseline - 0.5, baseline - 1.0, baseline)
    assert (share, lo, hi) == pytest.approx((0.5, 0.5, 0.5))
    noisy = baseline - 1.0 + rng.normal(0, 0.3, 400)
    share, lo, hi = realised_share(noisy, baseline - 1.0, baseline)
    assert lo < 1.0 < hi and hi - lo < 0.2
    cnn = baseline - 1.0
    cnn[:5] = np.inf  # left out, not counted as a gain
    assert realised_share(cnn, baseline - 1.0, baseline)[0] == pytest.approx(1.0)
    assert np.isnan(realised_share(baseline, baseline, baseline)[0])  # nothing to realise
    median, lo, hi = bootstrap_interval(np.arange(101.0))
    assert median == 50.0 and lo < 50.0 < hi


def test_the_oracle_compared_with_itself_realises_all_its_gain(rng):
    oracle = OraclePlanner()
    maps = np.stack([example_patch(rng) for _ in range(4)])
    legs = ["LF", "RF", "LH", "RH"]
    table = compare_on_maps(
        oracle,
        oracle,
        BaselinePlanner(),
        maps,
        [(20, 20)] * 4,
        legs,
        get_foot("ball"),
        CostNormalisers(),
    )
    assert len(table) == 4
    reference = reference_plans(
        oracle, BaselinePlanner(), maps, [(20, 20)] * 4, legs, get_foot("ball"), CostNormalisers()
    )
    again = compare_on_maps(
        oracle,
        None,
        None,
        maps,
        [(20, 20)] * 4,
        legs,
        get_foot("ball"),
        CostNormalisers(),
        reference=reference,
    )
    assert again.equals(table)  # a reference computed once serves every CNN
    np.testing.assert_allclose(table["je_cnn"], table["je_oracle"])
    np.testing.assert_allclose(table["je_cnn_matched"], table["je_oracle"])  # ratio 1
    np.testing.assert_allclose(table["regret"], 0.0)
    np.testing.assert_allclose(table["slope"], 1.0)
    assert np.all(table["moved_cnn_m"] == table["moved_oracle_m"])


def test_recorded_maps_are_the_walks_own_and_leave_it_unchanged():
    from replicate.planner import BaselinePlanner as Baseline
    from replicate.sim.metrics import walk_digest
    from replicate.sim.recording import RecordingPlanner
    from replicate.sim.walk import WalkConfig, run_walk

    config = WalkConfig(terrain="flat", foot="ball", planner="baseline", distance=0.3, seed=0)
    plain = run_walk(config)
    recorder = RecordingPlanner(Baseline())
    recorded = run_walk(WalkConfig(**{**config.__dict__, "planner": recorder}))
    assert walk_digest(recorded.footholds) == walk_digest(plain.footholds)
    assert len(recorder.maps) == len(plain.footholds) >= 4
    assert recorder.legs == plain.footholds["leg"].tolist()
    maps = np.stack(recorder.maps)
    assert maps.shape[1:] == (40, 40)
    # flat ground about 0.54 m below the hip (the standing pose), with the map's 1 mm noise
    assert np.nanmedian(maps) == pytest.approx(-0.54, abs=0.04)
    assert np.nanstd(maps[0]) < 0.01
