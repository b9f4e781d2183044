"""Planners: baseline behaviour on a built map, the oracle's argmin, CNN vs oracle, mirroring."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from replicate.cost import (
    NoFeasibleFoothold,
    argmin_cell,
    distance_cost,
    foothold_total,
    smooth_cost,
)
from replicate.foot import BALL, FLAT, SOFT, FootShape
from replicate.labels import LabelSpec
from replicate.maps import cell_position, mirror_index, mirror_map, position_cell
from replicate.model import FootholdNet
from replicate.planner import BaselinePlanner, CnnPlanner, OraclePlanner
from replicate.rebalance import ClassTable, default_class_table, merge_levels

RES = 0.02
HIP = 0.54


def _flat(height: float = -HIP) -> np.ndarray:
    return np.full((40, 40), height, dtype=np.float64)


def test_baseline_leaves_a_slope_for_the_nearest_flat_disc_across_a_hole():
    x = ((np.arange(40) - 19.5) * RES)[:, None] + np.zeros((1, 40))
    # A 45 deg ridge 12 cm high across the map, the nominal foothold (23, 27) on its rising
    # side, flat ground on both sides, and a NaN hole in the flat ground just behind the nominal.
    h = -HIP + np.maximum(0.0, 0.12 - np.abs(x - 0.13))
    nominal = (23, 27)
    h[18:21, 25:30] = np.nan
    planner = BaselinePlanner()
    t = planner.traversability(h)
    assert not t["traversable"][nominal] and t["traversable"][10, 27]
    choice = planner.plan(h, nominal, BALL)
    assert choice.feasible
    # Brute force: the nearest cell within 0.175 m whose 0.045 m disc is wholly traversable.
    best = None
    for i in range(40):
        for j in range(40):
            d = np.hypot(i - nominal[0], j - nominal[1]) * RES
            if d > 0.175 + 1e-9:
                continue
            disc_ok = all(
                0 <= i + a < 40 and 0 <= j + b < 40 and t["traversable"][i + a, j + b]
                for a in range(-2, 3)
                for b in range(-2, 3)
                if (a * a + b * b) * RES**2 <= 0.045**2 + 1e-12
            )
            if disc_ok and (best is None or d < best - 1e-12):
                best = d
    chosen = np.hypot(choice.index[0] - nominal[0], choice.index[1] - nominal[1]) * RES
    assert chosen == pytest.approx(best)
    assert not np.isnan(h[choice.index])
    assert choice.position[2] == pytest.approx(-HIP + 0.01, abs=1e-9)  # flat disc mean + 1 cm
    # Everything untraversable: NoFeasibleFoothold, naming why, with the nominal as fallback.
    rough = _flat() + np.random.default_rng(0).normal(size=(40, 40)) * 0.2
    with pytest.raises(NoFeasibleFoothold, match="wholly traversable") as raised:
        planner.plan(rough, nominal, BALL)
    fallback = raised.value.fallback
    assert not fallback.feasible and fallback.index == nominal


def test_baseline_ignores_the_foot():
    h = _flat() + np.random.default_rng(1).normal(size=(40, 40)) * 0.01
    planner = BaselinePlanner()
    a, b = planner.plan(h, (23, 27), BALL), planner.plan(h, (23, 27), SOFT)
    assert a.index == b.index


def test_oracle_chooses_the_argmin_of_its_own_cost_map():
    rng = np.random.default_rng(2)
    h = _flat() + rng.normal(size=(40, 40)) * 0.01
    oracle = OraclePlanner(LabelSpec(cost_range=(0.0, 5.0)))
    for foot in (BALL, FLAT, SOFT):
        choice = oracle.plan(h, (23, 27), foot)
        alpha = 35.0  # classes per metre, added to the class-index cost map
        total = smooth_cost(choice.cost_map, 5) + distance_cost((40, 40), (23, 27), alpha, RES)
        assert choice.index == np.unravel_index(np.argmin(total), total.shape)
        assert choice.cost == pytest.approx(total.min())
        assert np.isfinite(choice.cost_map[choice.index])


@pytest.mark.parametrize("leg", ["RF", "LH", "RH"])
def test_every_planner_is_mirror_consistent(leg):
    rng = np.random.default_rng(3)
    h = _flat() + rng.normal(size=(40, 40)) * 0.02
    torch.manual_seed(0)
    table = merge_levels(np.ones(256), 5)
    planners = [OraclePlanner(), BaselinePlanner(), CnnPlanner(FootholdNet(num_classes=5), table)]
    mx = -1 if leg[1] == "H" else 1
    my = -1 if leg[0] == "R" else 1
    mirrored = h[::mx, ::my]
    nominal = (23, 27)
    m_nominal = (
        nominal[0] if mx > 0 else 39 - nominal[0],
        nominal[1] if my > 0 else 39 - nominal[1],
    )
    for planner in planners:
        lf = planner.plan(h, nominal, SOFT, "LF")
        other = planner.plan(mirrored, m_nominal, SOFT, leg)
        expect = (
            lf.index[0] if mx > 0 else 39 - lf.index[0],
            lf.index[1] if my > 0 else 39 - lf.index[1],
        )
        assert other.index == expect, type(planner).__name__
        finite = np.isfinite(lf.cost_map)
        np.testing.assert_array_equal(finite, np.isfinite(other.cost_map[::mx, ::my]))


def test_cnn_planner_agrees_with_the_oracle_on_a_flat_map(small_dataset):
    from conftest import training_batch

    from replicate.shards import Dataset
    from replicate.train import weighted_loss

    x, f, y, weights, table = training_batch(small_dataset, 5)
    data = Dataset(small_dataset)
    torch.manual_seed(0)
    model = FootholdNet(num_classes=table.n_classes, dropout=0.0)
    optimiser = torch.optim.AdamW(model.parameters(), lr=2e-3)
    feet = f.shape[1]
    for step in range(60):
        k = step % len(x)
        optimiser.zero_grad()
        logits = model.forward_grouped(x[k : k + 1], f[k : k + 1])
        weighted_loss(logits, y[k * feet : (k + 1) * feet], weights, ordinal=False).backward()
        optimiser.step()
    cnn = CnnPlanner(model, table)
    oracle = OraclePlanner(data.label_spec, table=table)
    flat = _flat()
    agree = np.isfinite(cnn.cost_map(flat, FLAT)) == np.isfinite(oracle.cost_map(flat, FLAT))
    assert agree.mean() > 0.6


def test_bad_inputs_raise_or_warn():
    torch.manual_seed(0)
    cnn = CnnPlanner(FootholdNet(num_classes=5), merge_levels(np.ones(256), 5))
    with pytest.raises(ValueError, match="40 x 40"):
        cnn.plan(np.zeros((30, 40)), (5, 5), BALL)
    with pytest.warns(UserWarning, match="extrapolating"):
        cnn.plan(_flat(), (23, 27), FootShape(3.5, 0.0))
    for planner in (cnn, OraclePlanner(), BaselinePlanner()):
        with pytest.raises(ValueError, match="outside"):
            planner.plan(_flat(), (40, 3), BALL)
        with pytest.raises(ValueError, match="unknown leg"):
            planner.plan(_flat(), (3, 3), BALL, leg="XX")
    holed = _flat()
    holed[20:23, 25:29] = np.nan
    choice = OraclePlanner().plan(holed, (21, 27), FLAT)
    assert np.isinf(choice.cost_map[21, 27]) and not np.isnan(holed[choice.index])


def test_map_helpers_round_trip():
    for index in [(0, 0), (23, 27), (39, 39)]:
        assert position_cell(cell_position(index, (40, 40), RES), (40, 40), RES) == index
    with pytest.raises(ValueError, match="outside"):
        position_cell((1.0, 0.0), (40, 40), RES)


def test_closed_form_normals_match_numpy_eigh():
    from replicate.planner import smallest_eigenvector

    rng = np.random.default_rng(4)
    m = rng.normal(size=(2000, 3, 3)) * np.array([1.0, 1.0, 0.05])[None, :, None]
    a = m @ m.transpose(0, 2, 1)
    ours = smallest_eigenvector(a)
    ref = np.linalg.eigh(a)[1][..., :, 0]
    np.testing.assert_allclose(np.abs((ours * ref).sum(axis=-1)), 1.0, atol=1e-9)
    flat = np.diag([1.0, 1.0, 0.0])[None]  # points on a horizontal plane
    np.testing.assert_allclose(np.abs(smallest_eigenvector(flat)[0]), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(smallest_eigenvector(np.zeros((1, 3, 3)))[0], [0, 0, 1])


def _checkpoint(path, model, table, **extra):
    from replicate.checkpoint import CHECKPOINT_FORMAT, save_checkpoint

    payload = {
        "format": CHECKPOINT_FORMAT,
        "model_config": model.config_dict(),
        "model_state": model.state_dict(),
        "class_table": table.as_dict(),
        **extra,
    }
    return save_checkpoint(path, payload)


def test_cnn_planner_treats_heights_outside_the_trained_range_as_infeasible(tmp_path):
    from replicate.planner import reachable_height_range

    torch.manual_seed(0)
    table = merge_levels(np.ones(256), 5)
    model = FootholdNet(num_classes=5)
    cnn = CnnPlanner(model, table, height_range=(-0.8, 0.0))
    # Heights of -1.5 m (a pit below the leg's reach): J_K reaches nothing there, so neither may
    # the network; heights of -1e6 m are no hip-centred map in metres and are refused.
    with pytest.raises(NoFeasibleFoothold, match="CnnPlanner") as raised:
        cnn.plan(_flat(-1.5), (23, 27), BALL)
    deep = raised.value.fallback
    assert not deep.feasible and deep.cost == np.inf and np.isinf(deep.cost_map).all()
    with pytest.raises(ValueError, match="expected heights in metres relative to the hip"):
        cnn.plan(_flat(-1e6), (23, 27), BALL)
    # Half the map beyond the range (a pit, and a wall above the hip): only the rest is chosen.
    h = _flat()
    h[:, :20] = -1.5
    h[:5, 20:] = 0.3
    choice = cnn.plan(h, (10, 10), BALL)
    assert np.isinf(choice.cost_map[:, :20]).all() and np.isinf(choice.cost_map[:5]).all()
    assert choice.index[1] >= 20 and choice.index[0] >= 5
    assert choice.position[2] == pytest.approx(-HIP)
    assert CnnPlanner(model, table).height_range is None  # None: no check
    with pytest.raises(ValueError, match="height_range"):
        CnnPlanner(model, table, height_range=(0.0, -0.8))
    # from_checkpoint: the range the checkpoint records, else the robot's reachable heights.
    recorded = _checkpoint(tmp_path / "a.pt", model, table, height_range=[-0.7, -0.3])
    planner = CnnPlanner.from_checkpoint(recorded, optimise=False)
    assert planner.height_range == (-0.7, -0.3)
    with pytest.raises(NoFeasibleFoothold, match="outside the network's height range"):
        planner.plan(_flat(-0.75), (23, 27), BALL)
    old = _checkpoint(tmp_path / "b.pt", model, table)
    planner = CnnPlanner.from_checkpoint(old, optimise=False)
    lo, hi = planner.height_range
    assert planner.height_range == reachable_height_range() and -0.8 < lo < -0.7 and hi == 0.0
    with pytest.raises(NoFeasibleFoothold):
        planner.plan(_flat(-1.5), (23, 27), BALL)
    broken = _checkpoint(tmp_path / "c.pt", model, table, height_range=[float("nan"), 0.0])
    with pytest.raises(ValueError, match="height_range"):
        CnnPlanner.from_checkpoint(broken, optimise=False)


def test_cnn_planner_rejects_a_non_finite_alpha_d():
    table = merge_levels(np.ones(256), 5)
    model = FootholdNet(num_classes=5)
    for alpha_d in (float("nan"), float("inf"), -1.0):
        with pytest.raises(ValueError, match="alpha_d"):
            CnnPlanner(model, table, alpha_d=alpha_d)
    with pytest.raises(ValueError, match="smoothing"):
        CnnPlanner(model, table, smoothing=4)


def test_oracle_planner_rejects_an_inverted_cost_range():
    with pytest.raises(ValueError, match="cost_range"):
        OraclePlanner(LabelSpec(cost_range=(5.0, 0.0)))
    with pytest.raises(ValueError, match="cost_range"):
        OraclePlanner(LabelSpec(cost_range=(1.0, 1.0)))
    with pytest.raises(ValueError, match="alpha_d"):
        OraclePlanner(alpha_d=float("nan"))


def test_baseline_planner_rejects_a_zero_resolution():
    for resolution in (0, 0.0, -0.02, float("nan")):
        with pytest.raises(ValueError, match="resolution"):
            BaselinePlanner(resolution=resolution)


def test_baseline_config_rejects_non_positive_radii_and_thresholds():
    from replicate.planner import BaselineConfig

    positive = (
        "smoothing_radius",
        "normal_radius",
        "search_radius",
        "disc_radius",
        "step_radius",
        "critical_slope",
        "critical_roughness",
        "critical_step",
        "score_threshold",
    )
    for name in positive:
        for value in (0.0, -0.05, float("nan"), float("inf")):
            with pytest.raises(ValueError, match=name):
                BaselineConfig(**{name: value})
    with pytest.raises(ValueError, match="score_threshold"):
        BaselineConfig(score_threshold=1.5)
    with pytest.raises(ValueError, match="height_offset"):
        BaselineConfig(height_offset=float("nan"))
    BaselineConfig(height_offset=0.0, step_filter=True)  # zero offset and the step filter are fine


def _expectations():
    from pathlib import Path

    return np.load(Path(__file__).parent / "expectations" / "planners.npz")


#: The distance weight the expectations were recorded with [levels per metre].
RECORDED_ALPHA_LEVELS = 35.0 * 255 / 16


def test_oracle_and_baseline_give_the_results_recorded_before_the_latency_work():
    """Issue #17: the faster J_K (one forward kinematics for both collision checks, the
    self-collision broad phase in one product per joint) and any later speed-up keep the oracle's
    cost maps and choices and the baseline's choices of the code before it
    (``tests/expectations/make_planner_expectations.py``): 27 maps of every tile kind, missing
    cells, four legs, two feet."""
    from replicate.evaluate import nominal_cell
    from replicate.kinematics import kinematic_terms

    d = _expectations()
    oracle, baseline = OraclePlanner(), BaselinePlanner()
    nominal = nominal_cell((40, 40))
    legs = ("LF", "RF", "LH", "RH")
    for k, h in enumerate(d["elevation"]):
        terms = kinematic_terms(h)
        for name in ("reachable", "leg_collision", "self_collision"):
            np.testing.assert_array_equal(getattr(terms, name), d[name][k], err_msg=name)
        np.testing.assert_allclose(terms.margin, d["margin"][k], rtol=0, atol=1e-12)
        for f, foot in enumerate((SOFT, BALL)):
            cost = oracle.level_map(h, foot)
            np.testing.assert_allclose(cost, d["oracle_cost"][k, f], rtol=0, atol=1e-9)
            np.testing.assert_array_equal(
                oracle.cost_map(h, foot), oracle.table.fractional_classes(cost)
            )
            for n, leg in enumerate(legs):
                # The record's selection: J_CNN levels plus 35 classes per metre through the
                # mean class width (255 / 16 levels), the reading before issue 25.
                mirrored = oracle.level_map(mirror_map(h, leg), foot)
                index = mirror_index(nominal, h.shape, leg)
                total = foothold_total(mirrored, index, RECORDED_ALPHA_LEVELS)
                best = argmin_cell(total)  # none feasible: the planner keeps the nominal
                chosen = nominal if best is None else mirror_index(best, h.shape, leg)
                assert chosen == tuple(d["oracle_index"][k, f, n])
        np.testing.assert_allclose(baseline.cost_map(h, SOFT), d["baseline_cost"][k], atol=1e-12)
        for n, leg in enumerate(legs):
            try:
                choice = baseline.plan(h, nominal, SOFT, leg)
            except NoFeasibleFoothold as err:
                choice = err.fallback
            assert choice.index == tuple(d["baseline_index"][k, n])
            assert choice.feasible == d["baseline_feasible"][k, n]


def test_self_collision_with_shared_frames_equals_its_own_forward_kinematics():
    from replicate.kinematics import leg_kinematics
    from replicate.kinematics.collision import self_collision

    kin = leg_kinematics("LF")
    q = np.random.default_rng(3).uniform(kin.lower_limits, kin.upper_limits, (3000, 3))
    alone = self_collision(kin, q)
    assert alone.sum() >= 5
    np.testing.assert_array_equal(self_collision(kin, q, kin.joint_frames(q)), alone)


def test_plan_many_equals_one_plan_per_leg():
    """The four legs of a gait cycle in one call (one network batch for the CNN planner)."""
    from replicate.evaluate import nominal_cell

    d = _expectations()
    maps = [d["elevation"][k] for k in (0, 5, 24, 26)]
    legs = ["LF", "RF", "LH", "RH"]
    nominals = [nominal_cell((40, 40))] * 4
    torch.manual_seed(0)
    cnn = CnnPlanner(FootholdNet().eval(), merge_levels(np.ones(256), 17))
    for planner in (cnn, OraclePlanner(), BaselinePlanner()):
        many = planner.plan_many(maps, nominals, SOFT, legs)
        for choice, h, nominal, leg in zip(many, maps, nominals, legs, strict=True):
            one = planner.plan(h, nominal, SOFT, leg)
            assert choice.index == one.index and choice.feasible == one.feasible
            np.testing.assert_allclose(choice.cost_map, one.cost_map, rtol=0, atol=1e-4)
    assert cnn.plan_many([], [], SOFT, []) == []
    with pytest.raises(ValueError, match="legs"):
        cnn.plan_many(maps, nominals, SOFT, legs[:2])


class _FixedNetwork(torch.nn.Module):
    """A stand-in network whose class probabilities put each cell's expected class index at a
    given fractional value ``c``: mass ``1 - frac(c)`` on ``floor(c)``, ``frac(c)`` on the next."""

    def __init__(self, classes: np.ndarray, n_classes: int) -> None:
        super().__init__()
        low = np.floor(classes).astype(int)
        frac = classes - low
        p = np.full((1, n_classes, *classes.shape), 1e-12)
        i, j = np.indices(classes.shape)
        p[0, low, i, j] += 1 - frac
        p[0, low + 1, i, j] += frac
        self.logits = torch.from_numpy(np.log(p / p.sum(axis=1, keepdims=True)))

    def forward(self, x: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
        return self.logits.expand(len(x), *self.logits.shape[1:]).float()


@pytest.mark.parametrize("alpha_d", [10.0, 35.0, 70.0])
def test_a_planner_moves_2cm_iff_alpha_d_times_the_distance_is_below_the_class_gain(alpha_d):
    """Eq. 9 on the class index (issue 25): on a map of class 5 whose cell 2 cm from the nominal
    is Delta classes lower, the CNN planner and the oracle move there if and only if
    ``alpha_d * 0.02 < Delta`` (``alpha_d`` in classes per metre, no conversion). Smoothing 1:
    the 5 x 5 average is tested with ``foothold_total``."""
    nominal, neighbour = (23, 27), (24, 27)
    table = default_class_table()
    for factor in (0.9, 1.1):
        delta = factor * alpha_d * RES
        classes = np.full((40, 40), 5.0)
        classes[neighbour] -= delta
        expected = neighbour if factor > 1 else nominal
        cnn = CnnPlanner(
            _FixedNetwork(classes, table.n_classes), table, alpha_d=alpha_d, smoothing=1
        )
        np.testing.assert_allclose(cnn.cost_map(_flat(), BALL), classes, atol=1e-9)
        assert cnn.plan(_flat(), nominal, BALL).index == expected, (alpha_d, delta)
        oracle = OraclePlanner(alpha_d=alpha_d, smoothing=1, table=table)
        knots = np.concatenate([[-0.5], table.upper[:-1] + 0.5])
        levels = np.interp(classes, np.arange(table.n_classes) - 0.5, knots)  # the bins, inverted
        oracle.level_map = lambda elevation, foot, levels=levels: levels
        np.testing.assert_allclose(oracle.cost_map(_flat(), BALL), classes, atol=1e-9)
        assert oracle.plan(_flat(), nominal, BALL).index == expected, (alpha_d, delta)


def test_fractional_classes_interpolate_inside_each_bin_of_the_class_table():
    """A level maps linearly inside its class's bin (the levels that round into it) onto
    [k - 1/2, k + 1/2]: each representative level to its class index, the bin edges to the
    half-way points; the rounded level's class is the nearest index; inf stays inf."""
    table = ClassTable(np.array([0, 8, 10, 40, 255]), np.array([7, 9, 39, 254, 255]), (0.0, 5.0))
    levels = np.array([-0.5, 3.5, 7.5, 9.0, 24.5, 39.5, 147.0, 254.5, np.inf])
    np.testing.assert_allclose(
        table.fractional_classes(levels), [-0.5, 0, 0.5, 1.25, 2, 2.5, 3, 3.5, np.inf]
    )
    fine = np.arange(0.0, 254.0, 0.1) + 0.03  # no exact half-level (rint's ties)
    classes = table.fractional_classes(fine)
    assert np.all(np.diff(classes) > 0)
    np.testing.assert_array_equal(np.rint(classes), table.to_classes(np.rint(fine)))


def test_the_default_class_table_is_the_default_datasets():
    import json

    from conftest import ROOT

    rebalancing = json.loads((ROOT / "figures/default/03_rebalancing.json").read_text())
    table = default_class_table()
    assert table.lower.tolist() == rebalancing["rebalancing"]["class_lower"]
    assert table.upper.tolist() == rebalancing["rebalancing"]["class_upper"]


def test_the_oracle_uses_the_footprint_it_is_given_and_the_network_refuses_another():
    """A plateau 18 cm long, 3 cm high: the default 15.9 cm sole fits on it, a 31 cm sole
    straddles its edges there, so the oracle's cost at the plateau's centre rises with the longer
    sole and its choice moves; the network, trained on one footprint, refuses another."""
    x = (np.arange(40) - 19.5) * 0.02
    h = np.full((40, 40), -HIP)
    h[(np.abs(x[:, None]) < 0.09) & (np.abs(x[None, :]) < 0.2)] += 0.03
    oracle = OraclePlanner(alpha_d=5.0)
    long_sole = FootShape(0.0, 0.0, length=0.31, width=FLAT.width)
    short, long_ = oracle.plan(h, (20, 20), FLAT), oracle.plan(h, (20, 20), long_sole)
    assert long_.cost_map[20, 20] > short.cost_map[20, 20] + 1.0
    assert long_.index != short.index
    torch.manual_seed(0)
    cnn = CnnPlanner(FootholdNet(num_classes=5), merge_levels(np.ones(256), 5))
    with pytest.raises(ValueError, match=r"trained on the 0\.159 x 0\.056 m footprint"):
        cnn.plan(h, (20, 20), long_sole)


def test_every_planner_names_why_no_cell_is_feasible():
    """All missing: every planner raises NoFeasibleFoothold saying so, with the nominal as the
    fallback a walk goes on with."""
    torch.manual_seed(0)
    cnn = CnnPlanner(FootholdNet(num_classes=5), merge_levels(np.ones(256), 5))
    for planner in (OraclePlanner(), BaselinePlanner(), cnn):
        with pytest.raises(NoFeasibleFoothold, match="every cell is missing") as raised:
            planner.plan(np.full((40, 40), np.nan), (20, 21), SOFT, "RH")
        assert raised.value.fallback.index == (20, 21) and not raised.value.fallback.feasible
