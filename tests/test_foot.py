"""The foot model (eqs. 5, 8), its footprint on the grid and the design-space registry."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from replicate.foot import (
    BALL,
    FLAT,
    PRESETS,
    SOFT,
    FootShape,
    get_foot,
    training_feet,
    unseen_feet,
)


def test_presets_are_the_papers_feet():
    assert (BALL.cp, BALL.cr) == (2.4, 2.4)
    assert (FLAT.cp, FLAT.cr) == (0.0, 0.0)
    assert (SOFT.cp, SOFT.cr) == (-2.4, 0.0)
    for foot in PRESETS.values():
        assert (foot.length, foot.width) == (0.159, 0.056)
    assert get_foot("soft") is SOFT
    with pytest.raises(ValueError, match="unknown foot 'spiky'"):
        get_foot("spiky")


def test_sole_height_is_eq5_with_eq8_coefficients():
    foot = FootShape(1.5, -0.7)
    x = np.array([0.0, 0.05, -0.07, 0.02])
    y = np.array([0.0, 0.01, 0.02, -0.028])
    np.testing.assert_allclose(foot.sole_height(x, y), 1.5 * x**2 - 0.7 * y**2)
    np.testing.assert_array_equal(foot.coefficients, [0.0, 0.0, 1.5, 0.0, -0.7])
    # A ball sole rises away from its centre, the soft sole falls along x.
    assert BALL.sole_height(0.07, 0.0) > 0 > SOFT.sole_height(0.07, 0.0)
    assert FLAT.sole_height(0.07, 0.02) == 0


def test_footprint_on_the_grid():
    assert BALL.footprint_cells(0.02) == (8, 3)
    assert BALL.footprint_cells(0.01) == (16, 6)
    x, y = BALL.footprint_offsets(0.02)
    np.testing.assert_allclose(x, [-0.07, -0.05, -0.03, -0.01, 0.01, 0.03, 0.05, 0.07])
    np.testing.assert_allclose(y, [-0.02, 0.0, 0.02])
    assert BALL.footprint_window(0.02) == ((4, 3), (1, 1))
    with pytest.raises(ValueError, match="too coarse"):
        BALL.footprint_cells(0.03)
    for bad in (0.0, -0.02, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="resolution"):
            BALL.footprint_cells(bad)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"cp": float("nan"), "cr": 0.0}, "cp"),
        ({"cp": 0.0, "cr": float("inf")}, "cr"),
        ({"cp": 0.0, "cr": 0.0, "length": -0.1}, "positive"),
        ({"cp": 0.0, "cr": 0.0, "width": 0.0}, "positive"),
        ({"cp": "1", "cr": 0.0}, "cp"),
    ],
)
def test_bad_foot_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FootShape(**kwargs)


def test_training_and_unseen_feet_partition_the_design_grid():
    trained, unseen = training_feet(), unseen_feet()
    assert len(trained) == 13 and len(unseen) == 12
    values = [-2.4, -1.2, 0.0, 1.2, 2.4]
    grid = {(a, b) for a, b in itertools.product(values, values)}
    got_trained = {(f.cp, f.cr) for f in trained}
    got_unseen = {(f.cp, f.cr) for f in unseen}
    assert got_trained | got_unseen == grid
    assert not got_trained & got_unseen
    for foot in PRESETS.values():
        assert (foot.cp, foot.cr) in got_trained
    # Even index sum: the trained feet form a checkerboard with the corners and centre.
    index = {v: k for k, v in enumerate(values)}
    assert all((index[f.cp] + index[f.cr]) % 2 == 0 for f in trained)
    assert all(f.within_trained_range for f in trained + unseen)
    assert not FootShape(2.5, 0.0).within_trained_range
