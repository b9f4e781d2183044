"""docs/onnx.md's contract, written out in NumPy and ONNX Runtime alone
(``replicate.onnx_reference``), plans what ``CnnPlanner`` plans: the same cell and the cost within
1e-5, on 50 patches per leg with a trained network (issue 39)."""

from __future__ import annotations

import numpy as np
import pytest

from replicate.export import export_onnx
from replicate.foot import FootShape
from replicate.onnx_reference import ReferencePlanner
from replicate.paths import project_root
from replicate.planner import CnnPlanner
from replicate.terrain import example_patch

LEGS = ("LF", "RF", "LH", "RH")


def _network():
    """A trained network of the repository: the default one when committed, else the study's."""
    for path in (
        project_root() / "figures" / "default" / "network" / "best.pt",
        project_root() / "figures" / "study" / "network" / "best.pt",
    ):
        if path.is_file():
            return path
    pytest.skip("no committed network")


def _patches(n: int, seed: int) -> list[np.ndarray]:
    """Terrain patches of the training's kind, some with missing cells and some with cells
    below the trained heights (infeasible), each its own hip height."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        patch = example_patch(rng, hip_height=float(rng.uniform(0.44, 0.58))).astype(np.float64)
        if k % 5 == 1:
            i, j = rng.integers(0, 34, 2)
            patch[i : i + 6, j : j + 4] = np.nan
        if k % 7 == 3:
            patch[:3] = -1.5
        out.append(patch)
    return out


@pytest.fixture(scope="module")
def planners(tmp_path_factory):
    checkpoint = _network()
    eager = CnnPlanner.from_checkpoint(checkpoint, backend="eager")
    path = export_onnx(eager, tmp_path_factory.mktemp("onnx") / "best.onnx")
    return eager, ReferencePlanner(path)


@pytest.mark.parametrize("leg", LEGS)
def test_the_reference_plans_the_cnn_planners_cell_and_cost(planners, leg):
    eager, reference = planners
    rng = np.random.default_rng(LEGS.index(leg))
    same = 0
    for k, patch in enumerate(_patches(50, seed=10 + LEGS.index(leg))):
        foot = (float(rng.uniform(-2.4, 2.4)), float(rng.uniform(-2.4, 2.4)))
        nominal = (int(rng.integers(14, 26)), int(rng.integers(14, 26)))
        ours = eager.plan(patch, nominal, FootShape(*foot), leg)
        theirs = reference.plan(patch, nominal, foot, leg)
        assert theirs.cell == ours.index, (k, foot, nominal)
        assert theirs.cost == pytest.approx(ours.cost, abs=1e-5)
        finite = np.isfinite(ours.cost_map)
        total = eager.total_map(patch, nominal, FootShape(*foot), leg)
        np.testing.assert_allclose(theirs.total, total, atol=1e-5)
        same += int(finite.any())
    assert same >= 45  # the patches are plannable, not all infeasible


def test_the_reference_says_when_no_cell_is_feasible(planners):
    _, reference = planners
    choice = reference.plan(np.full((40, 40), np.nan), (20, 20), (0.0, 0.0), "LF")
    assert choice.cell is None and choice.position is None and np.isinf(choice.total).all()
