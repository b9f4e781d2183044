"""Evaluation metrics (eq. 13) against hand-worked examples and the authors' released numbers."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from replicate.evaluate import (
    confusion_matrix,
    foothold_regret,
    label_levels,
    metrics_from_confusion,
    nominal_cell,
    rmse_per_map,
)
from replicate.planner import expected_levels
from replicate.rebalance import merge_levels

REFERENCE = ROOT.parent / "shared" / "reference"


def test_eq13_on_a_hand_computed_example():
    true = np.array([[[0, 1], [2, 3]], [[1, 1], [1, 1]]])
    pred = np.array([[[0, 2], [2, 1]], [[1, 1], [1, 3]]])
    # Map 1: errors 0, 1, 0, 2 -> mean of squares 5/4; map 2: 0, 0, 0, 2 -> 4/4.
    assert rmse_per_map(true, pred) == pytest.approx(np.sqrt((5 / 4 + 4 / 4) / 2))
    m = metrics_from_confusion(confusion_matrix(true, pred, 4))
    assert m.rmse == pytest.approx(rmse_per_map(true, pred))  # equal-size maps: the same
    assert m.accuracy == pytest.approx(5 / 8)
    assert m.within_one == pytest.approx(6 / 8)
    # IoU per class: 0: 1/1, 1: 4/(5+5-4)=2/3... computed from the matrix by hand:
    cm = confusion_matrix(true, pred, 4)
    tp = np.diag(cm)
    union = cm.sum(0) + cm.sum(1) - tp
    assert m.miou == pytest.approx(np.mean(tp[union > 0] / union[union > 0]))


@pytest.mark.skipif(not REFERENCE.is_dir(), reason="../shared/reference is not beside this clone")
def test_metrics_reproduce_the_released_models_numbers():
    cm = np.loadtxt(REFERENCE / "released_model_test_confusion_matrix.csv", delimiter=",")
    m = metrics_from_confusion(cm)
    assert m.accuracy == pytest.approx(0.892, abs=5e-4)
    assert m.rmse == pytest.approx(0.59, abs=5e-3)
    assert m.within_one == pytest.approx(0.988, abs=5e-4)
    assert m.miou == pytest.approx(0.746, abs=5e-4)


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
    infeasible = network.copy()
    analytic_inf = analytic.copy()
    analytic_inf[0, 9:12, 9:12] = np.inf
    picked_bad = foothold_regret(analytic_inf, infeasible, nominal, alpha_d=0.0)
    assert np.isinf(picked_bad.regret[0])


def test_expected_levels_and_label_levels():
    counts = np.ones(256)
    table = merge_levels(counts, 3)
    probs = np.zeros((1, 3, 1, 2))
    probs[0, 0, 0, 0] = 1.0  # class 0 for sure
    probs[0, 2, 0, 1] = 0.9  # infeasible most likely
    probs[0, 1, 0, 1] = 0.1
    levels = expected_levels(probs, table)
    assert levels[0, 0, 0] == pytest.approx(table.representative_levels[0])
    assert np.isinf(levels[0, 0, 1])
    np.testing.assert_array_equal(label_levels(np.array([0, 254, 255], np.uint8)), [0, 254, np.inf])


def test_nominal_cell_is_the_standing_foot():
    i, j = nominal_cell((40, 40))
    assert (i, j) == (23, 27)  # x = +0.06 m, y = +0.15 m from the LF hip
