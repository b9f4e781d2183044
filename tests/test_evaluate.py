"""Evaluation metrics (eq. 13) against hand-worked examples and the authors' released numbers."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from replicate.cost import NoFeasibleFoothold
from replicate.evaluate import (
    confusion_matrix,
    foothold_regret,
    latency_table,
    metrics_from_confusion,
    near_border_share,
    nominal_cell,
    reweight_infeasible,
    rmse_per_map,
)
from replicate.foot import BALL
from replicate.labels import level_costs
from replicate.paper import RELEASED_MODEL
from replicate.paths import reference_file
from replicate.planner import BaselinePlanner, expected_classes

CONFUSION = "released_model_test_confusion_matrix.csv"  # in reference/, committed


def test_eq13_on_a_hand_computed_example():
    true = np.array([[[0, 1], [2, 3]], [[1, 1], [1, 1]]])
    pred = np.array([[[0, 2], [2, 1]], [[1, 1], [1, 3]]])
    # Map 1: errors 0, 1, 0, 2 -> mean of squares 5/4; map 2: 0, 0, 0, 2 -> 4/4.
    assert rmse_per_map(true, pred) == pytest.approx(np.sqrt((5 / 4 + 4 / 4) / 2))
    m = metrics_from_confusion(confusion_matrix(true, pred, 4))
    assert m.rmse == pytest.approx(rmse_per_map(true, pred))  # equal-size maps: the same
    assert m.accuracy == pytest.approx(5 / 8)
    assert m.within_one == pytest.approx(6 / 8)
    # IoU per class, by hand. Cells (true -> pred): 0->0, 1->2, 2->2, 3->1, 1->1, 1->1, 1->1, 1->3.
    # IoU = tp / (truth + predicted - tp). Class 0: 1 / (1 + 1 - 1) = 1. Class 1: truth 5,
    # predicted 4, tp 3 -> 3/6. Class 2: truth 1, predicted 2, tp 1 -> 1/2. Class 3: 0 / 2.
    assert m.miou == pytest.approx((1 + 1 / 2 + 1 / 2 + 0) / 4)


def test_the_border_share_is_the_squared_error_where_one_side_is_infeasible():
    """Issue 27's metric, against the cells themselves: class 3 of 4 is the infeasible one."""
    rng = np.random.default_rng(4)
    true, pred = rng.integers(0, 4, (2, 6, 40, 40))
    squared = (true - pred) ** 2
    border = (true == 3) != (pred == 3)
    m = metrics_from_confusion(confusion_matrix(true, pred, 4))
    assert m.border_error_share == pytest.approx(squared[border].sum() / squared.sum())
    only_feasible = confusion_matrix(np.array([0, 1, 2]), np.array([1, 2, 0]), 4)
    assert metrics_from_confusion(only_feasible).border_error_share == 0.0


def test_metrics_reproduce_the_released_models_numbers():
    cm = np.loadtxt(reference_file(CONFUSION, ROOT), delimiter=",")
    m = metrics_from_confusion(cm)
    assert cm.shape == (21, 21) and cm.sum() == 84_000 * 40 * 40  # 84,000 test maps
    for name, published in RELEASED_MODEL.items():
        assert getattr(m, name) == pytest.approx(published, abs=5e-4), name


def test_regret_is_zero_for_the_same_map_and_the_cost_gap_otherwise():
    analytic = np.full((1, 12, 12), 50.0)
    analytic[0, 3:6, 3:6] = 0.0  # a good patch of ground away from the nominal
    nominal = (8, 8)
    same = foothold_regret(analytic, analytic.copy(), nominal, alpha_d=0.0)
    assert same.regret[0] == 0 and same.distance[0] == 0
    network = np.full((1, 12, 12), 50.0)
    network[0, 9:12, 9:12] = 0.0  # the network believes another corner is good
    worse = foothold_regret(analytic, network, nominal, alpha_d=0.0)
    # After the 5 x 5 average: 50 at the network's corner, 16 x 50 / 25 = 32 at the optimum.
    assert worse.regret[0] == pytest.approx(50.0 - 16 * 50.0 / 25)
    assert worse.distance[0] > 0.1
    # The chosen cells: one whose 5 x 5 window covers the good patch (centres 3-5), and the
    # network's corner.
    assert all(3 <= c <= 5 for c in worse.analytic_cell[0])
    assert min(worse.network_cell[0]) >= 9
    infeasible = network.copy()
    analytic_inf = analytic.copy()
    analytic_inf[0, 9:12, 9:12] = np.inf
    picked_bad = foothold_regret(analytic_inf, infeasible, nominal, alpha_d=0.0)
    assert np.isinf(picked_bad.regret[0])


def test_expected_classes_and_label_levels():
    probs = np.zeros((1, 3, 1, 2))
    probs[0, 0, 0, 0] = 1.0  # class 0 for sure
    probs[0, 2, 0, 1] = 0.9  # infeasible most likely
    probs[0, 1, 0, 1] = 0.1
    classes = expected_classes(probs)
    assert classes[0, 0, 0] == 0.0 and np.isinf(classes[0, 0, 1])
    # Near the workspace border: feasible most likely, the infeasible class 30 % likely.
    near = np.array([0.5, 0.2, 0.3]).reshape(1, 3, 1, 1)
    by_default = expected_classes(near)[0, 0, 0]
    old = expected_classes(near, "expected_level")[0, 0, 0]
    assert by_default == pytest.approx((0.5 * 0 + 0.2 * 1) / 0.7)  # renormalised
    assert old == pytest.approx(0.2 * 1 + 0.3 * 2)  # the infeasible class at its own index
    for rule in ("feasible_expectation", "expected_level"):
        assert np.isinf(expected_classes(probs, rule)[0, 0, 1])
    with pytest.raises(ValueError, match="cost_rule"):
        expected_classes(probs, "mode")
    np.testing.assert_array_equal(level_costs(np.array([0, 254, 255], np.uint8)), [0, 254, np.inf])


def test_nominal_cell_is_the_standing_foot():
    i, j = nominal_cell((40, 40))
    assert (i, j) == (23, 27)  # x = +0.06 m, y = +0.15 m from the LF hip


def test_feasibility_split_metrics_on_a_hand_worked_matrix():
    # Classes 0, 1, 2 feasible (2 is the most expensive), 3 infeasible; rows true, columns pred.
    cm = np.array(
        [
            [5, 1, 0, 0],  # 6 cheap cells: 5 right, 1 off by one
            [0, 3, 0, 1],  # 4 cells: 3 right, 1 called infeasible (off by 2)
            [0, 0, 2, 0],
            [2, 0, 1, 7],  # 10 infeasible: 7 right, 2 as class 0 (cheap), 1 as class 2
        ]
    )
    m = metrics_from_confusion(cm)
    assert m.feasible_accuracy == pytest.approx(10 / 12)
    assert m.feasible_rmse == pytest.approx(np.sqrt((1 * 1 + 1 * 4) / 12))
    assert m.infeasible_recall == pytest.approx(7 / 10)
    assert m.infeasible_precision == pytest.approx(7 / 8)
    assert m.infeasible_as_cheap == pytest.approx(3 / 10)  # the cheapest feasible: 2 + 0 + 1
    # Reweighted to a 20 % infeasible share: the infeasible row scaled, feasible rows kept in
    # proportion, the total unchanged.
    r = reweight_infeasible(cm, 0.2)
    assert r.sum() == pytest.approx(cm.sum())
    assert r[-1].sum() / r.sum() == pytest.approx(0.2)
    np.testing.assert_allclose(r[:-1] / r[:-1].sum(), cm[:-1] / cm[:-1].sum())
    assert metrics_from_confusion(r).infeasible_recall == pytest.approx(m.infeasible_recall)


def test_near_border_share_reads_the_workspace_margin_at_the_chosen_cells():
    """On flat ground at the standing height: the standing foot's cell is deep inside the
    workspace, a cell at the workspace's edge is within 3 cm of it, one outside counts too."""
    from replicate.kinematics.cost import kinematic_terms

    patch = np.full((40, 40), -0.54)
    margin = kinematic_terms(patch).margin
    nominal = nominal_cell(patch.shape)
    assert margin[nominal] > 0.03
    edge = np.argwhere(np.isfinite(margin) & (margin < 0.01))[0]
    outside = np.argwhere(~np.isfinite(margin))[0]
    patches = np.stack([patch] * 4)
    cells = np.array([nominal, edge, outside, (-1, -1)])
    assert near_border_share(patches, cells) == pytest.approx(2 / 3)
    assert near_border_share(patches[:1], cells[:1]) == 0.0


def test_latency_times_a_plan_that_finds_no_foothold_like_any_other():
    # A map the baseline rejects everywhere (rough everywhere) among flat ones: its plans raise
    # NoFeasibleFoothold, which the latency table times instead of failing on (notebook 05 met
    # such a test patch with the CNN planner).
    flat = np.full((40, 40), -0.54)
    rough = flat + np.random.default_rng(0).normal(size=(40, 40)) * 0.2
    planner = BaselinePlanner()
    with pytest.raises(NoFeasibleFoothold):
        planner.plan(rough, (23, 27), BALL)
    latency = latency_table({"baseline": planner}, [rough, flat, rough], (23, 27), BALL, 3)
    assert set(latency) == {"baseline"} and 0 < latency["baseline"] < 1e4
