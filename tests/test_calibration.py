"""The calibrated cost rule (issue 38): isotonic regression against a brute-force reference, the
monotone map's contract, its fit on a dataset's validation split, and the rule carried by the
checkpoint, the ONNX export and the ONNX contract's reference planner."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from replicate.calibration import (
    calibrate_checkpoint,
    fit_calibration,
    reliability_curve,
    validation_pairs,
)
from replicate.checkpoint import CHECKPOINT_FORMAT, load_checkpoint, save_checkpoint
from replicate.export import export_onnx, read_metadata
from replicate.foot import FootShape
from replicate.model import FootholdNet
from replicate.monotone import MonotoneMap, isotonic_fit
from replicate.onnx_reference import ReferencePlanner
from replicate.planner import CnnPlanner, expected_classes
from replicate.rebalance import read_classes
from replicate.shards import Dataset
from replicate.terrain import example_patch


def _brute_isotonic(y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The weighted least-squares non-decreasing fit by enumerating every partition into
    consecutive blocks (the optimum is block means; feasible when the means increase)."""
    n, best, best_cost = len(y), None, np.inf
    for cuts in itertools.product([0, 1], repeat=n - 1):
        bounds = [0, *[k + 1 for k, c in enumerate(cuts) if c], n]
        fit = np.empty(n)
        for a, b in itertools.pairwise(bounds):
            fit[a:b] = np.average(y[a:b], weights=w[a:b])
        if np.all(np.diff(fit) >= -1e-12):
            cost = float(np.sum(w * (y - fit) ** 2))
            if cost < best_cost:
                best, best_cost = fit, cost
    return best


def test_isotonic_fit_is_the_weighted_least_squares_monotone_fit(rng):
    for _ in range(20):
        y = rng.normal(size=8).cumsum() * rng.choice([-1, 1])
        w = rng.uniform(0.1, 3.0, 8)
        np.testing.assert_allclose(isotonic_fit(y, w), _brute_isotonic(y, w), atol=1e-9)
    sorted_y = np.arange(5.0)
    np.testing.assert_array_equal(isotonic_fit(sorted_y, np.ones(5)), sorted_y)


def test_monotone_map_recovers_a_known_shrinkage_and_keeps_inf(rng):
    true = rng.uniform(0, 15, 200_000)
    expected = 5.0 + 0.5 * (true - 5.0) + rng.normal(0, 0.05, true.size)  # half the contrast
    mapping = MonotoneMap.fit(expected, true)
    # E[true | expected] = 5 + 2 (expected - 5) inside the covered range
    probe = np.array([3.0, 5.0, 7.0, 9.0])
    np.testing.assert_allclose(mapping(probe), 5.0 + 2.0 * (probe - 5.0), atol=0.15)
    assert mapping.slope(3.0, 9.0) == pytest.approx(2.0, abs=0.05)
    assert np.all(np.diff(mapping(np.linspace(-5, 20, 500))) >= 0)
    assert np.isinf(mapping(np.array([np.inf]))[0])
    again = MonotoneMap.from_dict(mapping.as_dict())
    np.testing.assert_array_equal(again(probe), mapping(probe))
    curve = reliability_curve(expected, true)
    assert curve.gap() > 0.5
    assert reliability_curve(mapping(expected), true).gap() < 0.1


def test_monotone_map_rejects_bad_knots():
    with pytest.raises(ValueError, match="increase"):
        MonotoneMap(np.array([0.0, 0.0]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="finite"):
        MonotoneMap(np.array([0.0, 1.0]), np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="two"):
        MonotoneMap(np.array([0.0]), np.array([0.0]))
    with pytest.raises(ValueError, match="no cell"):
        MonotoneMap.fit(np.array([np.inf]), np.array([1.0]))


def test_the_calibrated_rule_needs_its_map():
    p = np.full((1, 5, 2, 2), 0.2)
    with pytest.raises(ValueError, match="needs a calibration"):
        expected_classes(p, "calibrated")
    doubled = MonotoneMap(np.array([0.0, 4.0]), np.array([0.0, 8.0]))
    np.testing.assert_allclose(expected_classes(p, "calibrated", doubled), 3.0)  # 1.5 x 2


def _checkpoint(dataset_dir, path):
    """An untrained network of the small dataset's class table, saved as a checkpoint."""
    data = Dataset(dataset_dir)
    table, _ = read_classes(dataset_dir, data.metadata["config_key"])
    torch.manual_seed(0)
    model = FootholdNet(num_classes=table.n_classes).eval()
    save_checkpoint(
        path,
        {
            "format": CHECKPOINT_FORMAT,
            "model_config": model.config_dict(),
            "model_state": model.state_dict(),
            "class_table": table.as_dict(),
            "label_spec": data.label_spec.as_dict(),
        },
    )
    return path


def test_calibration_is_fit_on_validation_cells_and_carried_everywhere(small_dataset, tmp_path):
    path = _checkpoint(small_dataset, tmp_path / "best.pt")
    planner = CnnPlanner.from_checkpoint(path, backend="eager")
    expected, true = validation_pairs(planner, small_dataset)
    assert expected.shape == true.shape and expected.size > 0
    assert np.all(np.isfinite(expected)) and np.all(np.isfinite(true))
    mapping, curve = fit_calibration(planner, small_dataset)
    assert mapping.cells == expected.size == int(curve.cells.sum())
    weights = load_checkpoint(path)["model_sha256"]
    calibrate_checkpoint(path, small_dataset)
    stored = load_checkpoint(path)
    assert stored["model_sha256"] == weights  # the weights are untouched
    assert MonotoneMap.from_dict(stored["calibration"]).as_dict() == mapping.as_dict()
    calibrated = CnnPlanner.from_checkpoint(path, backend="eager", cost_rule="calibrated")
    # the default backend (ONNX Runtime, exported beside the checkpoint) takes it as well
    default = CnnPlanner.from_checkpoint(path, cost_rule="calibrated")
    assert default.calibration.as_dict() == mapping.as_dict()
    plain = CnnPlanner.from_checkpoint(path, backend="eager")
    patch = example_patch(np.random.default_rng(0)).astype(np.float64)
    foot = FootShape(2.4, 2.4)
    np.testing.assert_allclose(
        calibrated.cost_map(patch, foot), mapping(plain.cost_map(patch, foot))
    )
    onnx = export_onnx(calibrated, tmp_path / "best.onnx")
    meta = read_metadata(onnx)
    assert meta["cost_rule"] == "calibrated" and meta["calibration"] == mapping.as_dict()
    reference = ReferencePlanner(onnx)
    ours = calibrated.plan(patch, (20, 20), foot, "RH")
    theirs = reference.plan(patch, (20, 20), (2.4, 2.4), "RH")
    assert theirs.cell == ours.index and theirs.cost == pytest.approx(ours.cost, abs=1e-5)
    with pytest.raises(ValueError, match="carries none"):
        CnnPlanner(plain.model, plain.table, cost_rule="calibrated")


class _HalfContrast:
    """A stand-in CNN planner whose cost is half the label's fractional class plus one: its
    spread is half the labels' everywhere, so the fitted stretch must be 2."""

    cost_rule, calibration, patch_cells, resolution, smoothing = (
        "feasible_expectation",
        None,
        40,
        0.02,
        5,
    )

    def __init__(self, dataset_dir):
        from replicate.labels import level_costs

        data = Dataset(dataset_dir)
        self.table, _ = read_classes(dataset_dir, data.metadata["config_key"])
        self.spec, self.level_costs = data.label_spec, level_costs

    def cost_maps(self, maps, feet):
        out = []
        for patch, foot in zip(maps, feet, strict=True):
            levels = self.spec.label(patch, [foot], "LF", self.resolution)[0]
            out.append(0.5 * self.table.fractional_classes(self.level_costs(levels)) + 1.0)
        return np.stack(out)


def test_the_contrast_stretch_restores_a_halved_spread(small_dataset):
    from replicate.calibration import fit_contrast_stretch

    mapping = fit_contrast_stretch(_HalfContrast(small_dataset), small_dataset)
    assert mapping.kind == "contrast" and mapping.cells > 0
    assert mapping.slope(0.0, 10.0) == pytest.approx(2.0, rel=1e-6)
    assert MonotoneMap.from_dict(mapping.as_dict()).kind == "contrast"
    with pytest.raises(ValueError, match="positive factor"):
        MonotoneMap.stretch(0.0)
