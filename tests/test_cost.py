"""The analytic terrain cost (eqs. 6, 7), smoothing and selection (eqs. 1, 2, 9).

References are independent of the implementation: ``numpy.linalg.lstsq`` per cell on windows
gathered by clamped indexing (not ``np.pad``), closed-form quadratics, and hand-built maps.
"""

from __future__ import annotations

import numpy as np
import pytest

from replicate.cost import (
    CostNormalisers,
    CostWeights,
    NoFeasibleFoothold,
    argmin_cell,
    cost_from_fit,
    distance_cost,
    fit_terrain,
    foothold_total,
    select_foothold,
    smooth_cost,
    terrain_cost,
)
from replicate.foot import BALL, FLAT, SOFT, FootShape

RES = 0.02


def reference_fit(elevation: np.ndarray, i: int, j: int, resolution: float = RES):
    """lstsq fit of the footprint window of cell (i, j); indices clamped at the borders."""
    sx, sy = elevation.shape
    nx, ny = 8, 3
    xs = (np.arange(nx) - (nx - 1) / 2) * resolution
    ys = (np.arange(ny) - (ny - 1) / 2) * resolution
    rows = np.clip(np.arange(i - nx // 2, i - nx // 2 + nx), 0, sx - 1)
    cols = np.clip(np.arange(j - ny // 2, j - ny // 2 + ny), 0, sy - 1)
    h = elevation[np.ix_(rows, cols)].astype(np.float64).ravel()
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    a = np.stack([np.ones(nx * ny), gx.ravel(), gx.ravel() ** 2, gy.ravel(), gy.ravel() ** 2], 1)
    c, *_ = np.linalg.lstsq(a, h, rcond=None)
    return c, np.abs(h - a @ c).sum(), h


@pytest.mark.parametrize("shape", [(40, 40), (23, 17), (8, 3)])
def test_fit_equals_lstsq_cell_by_cell(rng, shape):
    elevation = (rng.normal(size=shape) * 0.05 - 0.5).astype(np.float32)
    fit = fit_terrain(elevation, BALL)
    assert fit.coefficients.shape == (*shape, 5)
    assert fit.residual.shape == shape
    for i in range(shape[0]):
        for j in range(shape[1]):
            c, jf, _ = reference_fit(elevation, i, j)
            np.testing.assert_allclose(fit.coefficients[i, j], c, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(fit.residual[i, j], jf, rtol=1e-9, atol=1e-12)


def test_exact_quadratic_terrain_returns_its_coefficients():
    c0, cx1, cx2, cy1, cy2 = -0.45, 0.3, 1.7, -0.2, -0.9
    sx, sy = 30, 20
    x = np.arange(sx)[:, None] * RES
    y = np.arange(sy)[None, :] * RES
    elevation = c0 + cx1 * x + cx2 * x**2 + cy1 * y + cy2 * y**2 + 0 * (x + y)
    fit = fit_terrain(elevation, BALL)
    interior = (slice(4, sx - 3), slice(1, sy - 1))  # footprints wholly inside the map
    np.testing.assert_allclose(fit.residual[interior], 0.0, atol=1e-12)
    np.testing.assert_allclose(fit.coefficients[interior][..., 2], cx2, rtol=1e-9)
    np.testing.assert_allclose(fit.coefficients[interior][..., 4], cy2, rtol=1e-9)
    # Slope and offset at the footprint's centre, half a cell behind the candidate in x.
    xc = x[4 : sx - 3] - RES / 2
    yc = y[:, 1 : sy - 1]
    np.testing.assert_allclose(fit.coefficients[interior][..., 1], cx1 + 2 * cx2 * xc + 0 * yc)
    np.testing.assert_allclose(fit.coefficients[interior][..., 3], cy1 + 2 * cy2 * yc + 0 * xc)
    expected_c0 = c0 + cx1 * xc + cx2 * xc**2 + cy1 * yc + cy2 * yc**2
    np.testing.assert_allclose(fit.coefficients[interior][..., 0], expected_c0, atol=1e-12)
    # Edge padding breaks the quadratic at the borders, where the fit is no longer exact.
    assert fit.residual[0, 0] > 1e-4


def test_terrain_cost_is_eq6():
    rng = np.random.default_rng(3)
    elevation = rng.normal(size=(20, 12)) * 0.03
    weights = CostWeights(alpha_f=1.5, alpha_x1=0.1, alpha_x2=0.2, alpha_y1=0.3, alpha_y2=0.4)
    norms = CostNormalisers(cx1=1.0, cx2=3.0, cy1=2.0, cy2=5.0)
    foot = FootShape(1.2, -2.4)
    cost = terrain_cost(elevation, foot, RES, weights, norms)
    for i, j in [(0, 0), (7, 5), (19, 11), (10, 0)]:
        c, jf, _ = reference_fit(elevation, i, j)
        expected = (
            1.5 * jf
            + 0.1 / 1.0 * abs(0.0 - c[1])
            + 0.2 / 3.0 * abs(1.2 - c[2])
            + 0.3 / 2.0 * abs(0.0 - c[3])
            + 0.4 / 5.0 * abs(-2.4 - c[4])
        )
        np.testing.assert_allclose(cost[i, j], expected, rtol=1e-9)


def test_flat_ground_costs_only_the_curvature_mismatch():
    elevation = np.full((40, 40), -0.5, dtype=np.float32)
    np.testing.assert_allclose(terrain_cost(elevation, FLAT), 0.0, atol=1e-12)
    # Default normalisers: curvature range 4.8, a_{n,2} = 0.25: 0.25 * 2.4 / 4.8 per axis.
    np.testing.assert_allclose(terrain_cost(elevation, BALL), 0.25, rtol=1e-9)
    np.testing.assert_allclose(terrain_cost(elevation, SOFT), 0.125, rtol=1e-9)


def test_one_fit_scores_every_foot():
    elevation = np.random.default_rng(4).normal(size=(40, 40)) * 0.02
    fit = fit_terrain(elevation, BALL)
    for foot in (BALL, FLAT, SOFT, FootShape(-1.2, 1.2)):
        np.testing.assert_array_equal(cost_from_fit(fit, foot), terrain_cost(elevation, foot))


def test_kernels_do_not_mutate_their_input():
    elevation = np.random.default_rng(5).normal(-0.54, 0.05, size=(40, 40)).astype(np.float32)
    elevation[3, 4] = np.nan
    before = elevation.copy()
    cost = terrain_cost(elevation, BALL)
    smooth_cost(cost)
    np.testing.assert_array_equal(elevation, before)


def _fig4_map() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A 40 x 40 hip-centred map: a hollow, a ridge (crest along y) and flat ground.

    Returns the map and, per feature, the cells where a footprint lies wholly on it.
    """
    n = 40
    x = (np.arange(n) - (n - 1) / 2)[:, None] * RES + np.zeros((1, n))
    y = (np.arange(n) - (n - 1) / 2)[None, :] * RES + np.zeros((n, 1))
    h = np.zeros((n, n))
    # Hollow: bowl of curvature +2.4 in both axes, radius 0.16 m, centred at (0.2, -0.2).
    r2 = (x - 0.2) ** 2 + (y + 0.2) ** 2
    hollow = r2 < 0.16**2
    h[hollow] = 2.4 * r2[hollow] - 2.4 * 0.16**2
    # Ridge: crest along y at x = -0.2, curvature -2.4 along x, half-width 0.15 m, for y > 0.05.
    u2 = (x + 0.2) ** 2
    ridge = (u2 < 0.15**2) & (y > 0.05)
    h[ridge] = 2.4 * 0.15**2 - 2.4 * u2[ridge]
    h += np.random.default_rng(0).normal(size=h.shape) * 2e-4  # sensor noise
    regions = {
        "hollow": r2 < 0.09**2,
        "crest": (np.abs(x + 0.2) <= 0.03) & (y > 0.1),
        "flat": ~((r2 < (0.16 + 0.1) ** 2) | ((np.abs(x + 0.2) < 0.15 + 0.1) & (y > 0.05 - 0.04))),
    }
    return (h - 0.5).astype(np.float32), regions


@pytest.mark.parametrize(
    "foot, region",
    [(BALL, "hollow"), (FLAT, "flat"), (SOFT, "crest")],
    ids=["ball-picks-hollow", "flat-picks-flat", "soft-picks-crest"],
)
@pytest.mark.parametrize("alpha_d", [0.0, 0.15])
def test_fig4_each_foot_picks_its_terrain(foot, region, alpha_d):
    """Paper Fig. 4: ball feet choose hollows, flat feet flat ground, soft feet bumps' crests."""
    elevation, regions = _fig4_map()
    cost = smooth_cost(terrain_cost(elevation, foot))
    choice = select_foothold(cost, (20, 20), alpha_d=alpha_d)
    assert regions[region][choice], f"{foot} chose {choice}, outside the {region}"
    for other in regions.keys() - {region}:
        assert not regions[other][choice]


def test_nan_makes_every_touching_footprint_infeasible():
    elevation = np.random.default_rng(6).normal(size=(40, 40)) * 0.02
    holed = elevation.copy()
    holed[20, 10] = np.nan
    cost = terrain_cost(holed, SOFT)
    fit = fit_terrain(holed, SOFT)
    assert not np.isnan(cost).any() and not np.isnan(fit.residual).any()
    expected = np.zeros((40, 40), dtype=bool)
    expected[20 - 3 : 20 + 5, 10 - 1 : 10 + 2] = True  # windows i-4..i+3, j-1..j+1 touch it
    np.testing.assert_array_equal(np.isinf(cost), expected)
    np.testing.assert_array_equal(~fit.valid, expected)
    assert np.isnan(fit.coefficients[expected]).all()
    # Every other cell is exactly what it was without the hole.
    clean = terrain_cost(elevation, SOFT)
    np.testing.assert_array_equal(cost[~expected], clean[~expected])


def test_nan_at_the_border_is_padded_like_any_edge_value():
    elevation = np.zeros((12, 6))
    elevation[0, 0] = np.nan
    cost = terrain_cost(elevation, FLAT)
    expected = np.zeros((12, 6), dtype=bool)
    expected[:5, :2] = True  # windows i-4..i+3, j-1..j+1 (clamped) reach (0, 0)
    np.testing.assert_array_equal(np.isinf(cost), expected)
    assert terrain_cost(np.full((8, 3), np.nan), FLAT).tolist() == [[np.inf] * 3] * 8


def test_border_cells_use_the_maps_edge_values():
    elevation = np.random.default_rng(7).normal(size=(16, 9)) * 0.03
    cost = terrain_cost(elevation, BALL)
    for i, j in [(0, 0), (0, 8), (15, 0), (15, 8), (2, 4), (14, 0)]:
        c, jf, _ = reference_fit(elevation, i, j)
        expected = 2 * jf + 0.25 / 2 * (abs(c[1]) + abs(c[3]))
        expected += 0.25 / 4.8 * (abs(2.4 - c[2]) + abs(2.4 - c[4]))
        np.testing.assert_allclose(cost[i, j], expected, rtol=1e-9)


@pytest.mark.parametrize(
    "elevation, resolution, match",
    [
        (np.zeros(40), RES, "2-D"),
        (np.zeros((2, 40, 40)), RES, "2-D"),
        (np.zeros((0, 40)), RES, "empty"),
        (np.zeros((40, 40)), float("nan"), "resolution"),
        (np.zeros((40, 40)), float("inf"), "resolution"),
        (np.zeros((40, 40)), -0.02, "resolution"),
        (np.zeros((7, 40)), RES, "does not fit"),
        (np.zeros((40, 2)), RES, "does not fit"),
        (np.array([[np.inf] * 5] * 9), RES, "inf"),
        (np.array([["a"] * 5] * 9), RES, "real heights"),
    ],
)
def test_bad_input_raises_value_error(elevation, resolution, match):
    with pytest.raises(ValueError, match=match):
        terrain_cost(elevation, BALL, resolution)
    with pytest.raises(ValueError, match=match):
        fit_terrain(elevation, BALL, resolution)


def test_smooth_cost_is_a_moving_average_keeping_infeasible_cells():
    cost = np.random.default_rng(8).uniform(size=(12, 10))
    smoothed = smooth_cost(cost, 5)
    for i, j in [(5, 5), (2, 2), (9, 7)]:
        np.testing.assert_allclose(smoothed[i, j], cost[i - 2 : i + 3, j - 2 : j + 3].mean())
    # Borders repeat the edge values.
    padded = np.pad(cost, 2, mode="edge")
    np.testing.assert_allclose(smoothed[0, 0], padded[0:5, 0:5].mean())
    # Infeasible stays infeasible, and counts as the largest finite cost around it.
    cost[5, 5] = np.inf
    cost[0, 9] = np.nan
    smoothed = smooth_cost(cost, 5)
    assert np.isinf(smoothed[5, 5]) and np.isinf(smoothed[0, 9])
    assert not np.isnan(smoothed).any()
    top = np.nanmax(cost[np.isfinite(cost)])
    window = cost[4:9, 3:8].copy()
    window[~np.isfinite(window)] = top
    np.testing.assert_allclose(smoothed[6, 5], window.mean())
    assert np.isinf(smooth_cost(np.full((6, 6), np.inf))).all()
    with pytest.raises(ValueError, match="odd"):
        smooth_cost(cost, 4)
    with pytest.raises(ValueError, match="2-D"):
        smooth_cost(np.zeros(5))


def test_select_foothold_is_eq1_argmin():
    cost = np.ones((10, 10))
    cost[2, 7] = 0.0
    assert select_foothold(cost, (5, 5), alpha_d=0.0) == (2, 7)
    # The distance term: moving 0.02 * hypot(3, 2) = 0.0721 m costs 35 * 0.0721 = 2.52 > 1.
    assert select_foothold(cost, (5, 5), alpha_d=35.0) == (5, 5)
    assert select_foothold(cost, (5, 5), alpha_d=13.0) == (2, 7)  # 13 * 0.0721 = 0.94 < 1
    np.testing.assert_allclose(
        distance_cost((10, 10), (5, 5), 35.0)[2, 7], 35.0 * RES * np.hypot(3, 2)
    )
    # Infeasible cells are never chosen, even at the nominal.
    cost[5, 5] = np.inf
    assert select_foothold(cost, (5, 5), alpha_d=35.0) in {(4, 5), (5, 4), (5, 6), (6, 5)}
    with pytest.raises(NoFeasibleFoothold):
        select_foothold(np.full((4, 4), np.inf), (1, 1), alpha_d=1.0)
    for nominal in [(10, 0), (-1, 3), (1,), (1.5, 2)]:
        with pytest.raises(ValueError, match="nominal"):
            select_foothold(np.ones((10, 10)), nominal, alpha_d=1.0)


def test_foothold_total_is_the_smoothed_cost_plus_the_distance_term(rng):
    cost = rng.uniform(0, 10, size=(12, 12))
    cost[3, 4] = np.inf
    total = foothold_total(cost, (6, 6), 35.0, RES, 5)
    np.testing.assert_array_equal(
        total, smooth_cost(cost, 5) + distance_cost((12, 12), (6, 6), 35.0, RES)
    )
    assert argmin_cell(total) == np.unravel_index(np.argmin(total), total.shape)
    assert argmin_cell(np.full((3, 3), np.inf)) is None
    # smoothing 1: the cost as given (NaN = infeasible), as select_foothold's default.
    cost[0, 0] = np.nan
    unsmoothed = foothold_total(cost, (6, 6), 0.0, RES, 1)
    assert np.isinf(unsmoothed[0, 0]) and unsmoothed[1, 1] == cost[1, 1]
    assert select_foothold(cost, (6, 6), alpha_d=35.0, resolution=RES, smoothing=5) == argmin_cell(
        total
    )
    with pytest.raises(ValueError, match="alpha_d"):
        foothold_total(cost, (6, 6), float("nan"))
