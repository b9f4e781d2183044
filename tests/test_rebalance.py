"""Algorithm 1, SEI (eq. 10) and the class weights (eq. 12), against the authors' release."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ROOT
from scipy.optimize import minimize_scalar

from replicate.paths import reference_file
from replicate.rebalance import ClassTable, class_weights, merge_levels, sei


def test_sei_of_uniform_is_one_and_of_one_class_is_zero():
    assert sei(np.full(17, 10)) == pytest.approx(1.0)
    assert sei(np.array([0, 0, 42, 0])) == 0.0
    assert sei(np.array([5])) == 0.0
    p = np.array([0.5, 0.25, 0.25])
    assert sei(p * 100) == pytest.approx(-(p * np.log(p)).sum() / np.log(3))
    with pytest.raises(ValueError):
        sei(np.array([-1, 2]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_algorithm1_covers_the_levels_with_near_equal_classes(seed):
    rng = np.random.default_rng(seed)
    counts = np.zeros(256, dtype=np.int64)
    counts[:255] = rng.exponential(1.0, 255) ** 3 * 1000  # skewed, like a cost histogram
    counts[255] = 10**6
    table = merge_levels(counts, 17)
    table.check()
    assert table.n_classes == 17
    assert table.lower[0] == 0 and table.upper[-2] == 254
    assert table.lower[-1] == table.upper[-1] == 255  # infeasible alone, last
    np.testing.assert_array_equal(table.lower[1:-1], table.upper[:-2] + 1)  # no gap, no overlap
    class_counts = table.class_counts(counts)
    assert class_counts.sum() == counts.sum() and (class_counts > 0).all()
    goal = counts[:255].sum() / 16
    # Near-equal: no class beyond the goal plus the largest single level it had to take.
    assert class_counts[:-1].max() <= goal + counts[:255].max()
    assert sei(class_counts[:-1]) > sei(counts[:255])
    lookup = table.lookup
    assert lookup[255] == 16 and lookup[0] == 0 and (np.diff(lookup[:255].astype(int)) >= 0).all()


def test_representative_costs_and_round_trip():
    counts = np.ones(256, dtype=np.int64)
    table = merge_levels(counts, 5, cost_range=(0.0, 2.54))
    reps = table.representative_costs
    assert np.isinf(reps[-1]) and np.all(np.diff(reps[:-1]) > 0)
    np.testing.assert_allclose(reps[0], (table.lower[0] + table.upper[0]) / 2 / 254 * 2.54)
    again = ClassTable.from_dict(json.loads(json.dumps(table.as_dict())))
    np.testing.assert_array_equal(again.lower, table.lower)
    np.testing.assert_array_equal(table.to_classes(np.array([0, 254, 255])), [0, 3, 4])


def test_too_many_classes_for_the_data_raise():
    counts = np.zeros(256, dtype=np.int64)
    counts[[3, 7]] = 5
    with pytest.raises(ValueError, match="cannot make"):
        merge_levels(counts, 17)
    with pytest.raises(ValueError, match="shape"):
        merge_levels(np.ones(10), 3)


def test_weights_reproduce_the_released_models_with_w_c_1_1():
    """The released weights are eq. 12 with w_c = 1.1 of the released class frequencies."""
    confusion = np.loadtxt(
        reference_file("released_model_test_confusion_matrix.csv", ROOT), delimiter=","
    )
    released = json.loads(reference_file("released_model_metadata.json", ROOT).read_text())
    target = np.array(released["classes_weights_with_workspace"])
    frequencies = confusion.sum(axis=1)  # true-class counts of the test split
    fit = minimize_scalar(
        lambda c: ((class_weights(frequencies, c) - target) ** 2).sum(),
        bounds=(1.01, 1.5),
        method="bounded",
    )
    assert fit.x == pytest.approx(1.1, abs=0.01)
    ours = class_weights(frequencies, 1.1)
    # Class 0's test frequency differs from its training frequency; the other 20 agree closely.
    np.testing.assert_allclose(ours[1:], target[1:], atol=0.1)
    with pytest.raises(ValueError, match="w_c"):
        class_weights(frequencies, 1.0)
