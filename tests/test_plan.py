"""The planner a user picks up (issue 39): README's examples run, ``load_planner`` and
``python -m replicate.plan`` give a foothold with every field explained, and bad input gets an
error that names it."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from replicate.cost import terrain_cost
from replicate.foot import FLAT, SOFT, FootShape
from replicate.paths import default_network, project_root
from replicate.planner import load_planner
from replicate.terrain import example_patch

needs_network = pytest.mark.skipif(
    not default_network().is_file(), reason="no committed default network"
)


def _patch(seed: int = 0) -> np.ndarray:
    return example_patch(np.random.default_rng(seed), hip_height=0.54).astype(np.float64)


def _plan(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "replicate.plan", *args],
        capture_output=True,
        text=True,
        cwd=project_root(),
        timeout=120,
    )


@needs_network
def test_readme_examples_run_on_a_patch_of_ones_own(tmp_path, monkeypatch):
    """Every Python block of README's "Plan with the trained network" and "Using the package",
    run as a new user would, in a folder with a ``my_patch.npy`` of their own."""
    readme = (project_root() / "README.md").read_text()
    start = readme.index("## Plan with the trained network")
    end = readme.index("## Layout")
    blocks = re.findall(r"```python\n(.*?)```", readme[start:end], flags=re.S)
    assert len(blocks) == 2
    np.save(tmp_path / "my_patch.npy", _patch())
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})


@needs_network
def test_the_command_plans_as_the_package_does_and_explains_its_fields(tmp_path):
    patch = _patch(1)
    np.save(tmp_path / "p.npy", patch)
    run = _plan(str(tmp_path / "p.npy"), "--cp", "1.2", "--cr", "-1.2", "--leg", "RH", "--json")
    assert run.returncode == 0, run.stderr
    assert "pybullet" not in (run.stdout + run.stderr).lower()
    out = json.loads(run.stdout)
    choice = load_planner("cnn").plan(patch, (20, 20), FootShape(1.2, -1.2), "RH")
    assert out["cell"] == list(choice.index) and out["feasible"] is True
    assert out["cost"] == pytest.approx(choice.cost, abs=1e-5)
    np.testing.assert_allclose(out["position_m"], choice.position, atol=1e-12)
    text = _plan(str(tmp_path / "p.npy"), "--cp", "0", "--cr", "0", "--planner", "baseline")
    assert text.returncode == 0 and "cell      (i, j)" in text.stdout and "hip frame" in text.stdout


def test_the_commands_help_is_plain_text():
    run = _plan("--help")
    assert run.returncode == 0 and "metres relative to the hip" in run.stdout
    assert not re.search(r":(func|class|meth|data):`|``", run.stdout)
    assert "pybullet build time" not in run.stdout + run.stderr


@pytest.mark.parametrize(
    "module",
    [
        "replicate.train",
        "replicate.dataset",
        "replicate.pipeline",
        "replicate.study",
        "replicate.contact",
        "replicate.cpu",
    ],
)
def test_every_commands_help_is_plain_text(module):
    """Issue 39: ``--help`` of each of the package's commands names its command, and carries
    no reStructuredText markup and no simulator banner."""
    run = subprocess.run(
        [sys.executable, "-m", module, "--help"],
        capture_output=True,
        text=True,
        cwd=project_root(),
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert f"python -m {module}" in run.stdout
    assert not re.search(r":(func|class|meth|mod|data|attr):`|``", run.stdout)
    assert "pybullet build time" not in run.stdout + run.stderr


def test_plain_text_drops_roles_and_literals():
    from replicate.cli import plain_text

    text = "see :func:`~replicate.cost.terrain_cost` and ``figures/<profile>/x.csv``"
    assert plain_text(text) == "see replicate.cost.terrain_cost and figures/<profile>/x.csv"


@needs_network
def test_bad_patches_get_errors_that_name_them(tmp_path):
    missing = np.full((40, 40), np.nan)
    np.save(tmp_path / "nan.npy", missing)
    out = json.loads(_plan(str(tmp_path / "nan.npy"), "--cp", "0", "--cr", "0", "--json").stdout)
    assert out["feasible"] is False and "every cell is missing" in out["reason"]
    np.save(tmp_path / "world.npy", _patch() + 0.54)  # the ground at 0 m: a world frame
    out = json.loads(_plan(str(tmp_path / "world.npy"), "--cp", "0", "--cr", "0", "--json").stdout)
    assert out["feasible"] is False and "the ground is near -0.54 m" in out["reason"]
    np.save(tmp_path / "mm.npy", _patch() * 1000)  # millimetres
    run = _plan(str(tmp_path / "mm.npy"), "--cp", "0", "--cr", "0")
    assert run.returncode == 2 and "expected heights in metres relative to the hip" in run.stderr
    (tmp_path / "junk.npy").write_bytes(b"not an array")
    run = _plan(str(tmp_path / "junk.npy"), "--cp", "0", "--cr", "0")
    assert run.returncode == 2 and "not a readable .npy" in run.stderr


def test_the_analytic_layer_and_the_planners_refuse_implausible_heights():
    millimetres = _patch() * 1000
    with pytest.raises(ValueError, match="expected heights in metres relative to the hip"):
        terrain_cost(millimetres, FLAT)
    with pytest.raises(ValueError, match=r"the ground is near -0\.54 m"):
        load_planner("baseline").plan(millimetres, (20, 20), SOFT)
    with pytest.raises(ValueError, match="unknown planner kind"):
        load_planner("astar")
    with pytest.raises(FileNotFoundError, match="no network at"):
        load_planner("cnn", checkpoint="nowhere/best.pt")


@needs_network
def test_the_committed_onnx_file_is_the_export_of_the_committed_network():
    """load_planner's committed CNN planner reads best.onnx alone (no PyTorch); it may, because
    that file is the export of the committed best.pt: same weights, class table, height range
    and calibration, probabilities within the backends' tolerance of the eager network's."""
    from replicate.backends import OUTPUT_TOLERANCE
    from replicate.export import is_current, probability_gap
    from replicate.planner import CnnPlanner, OnnxPlanner

    eager = CnnPlanner.from_checkpoint(default_network(), backend="eager")
    committed = load_planner("cnn")
    assert isinstance(committed, OnnxPlanner)
    assert committed.path == default_network().with_suffix(".onnx")
    assert is_current(committed.path, eager)
    assert probability_gap(committed, eager) <= OUTPUT_TOLERANCE
    patch = _patch(3)
    for leg in ("LF", "RH"):
        mine = committed.plan(patch, (20, 20), SOFT, leg)
        theirs = eager.plan(patch, (20, 20), SOFT, leg)
        assert mine.index == theirs.index and mine.cost == pytest.approx(theirs.cost, abs=1e-5)
    # A backend asked for by name goes through the checkpoint, as for any other network.
    assert load_planner("cnn", backend="eager").backend == "eager"


@needs_network
def test_the_committed_cnn_planner_loads_and_plans_without_pytorch():
    code = (
        "import sys, numpy as np\n"
        "from replicate.foot import FootShape\n"
        "from replicate.planner import load_planner\n"
        "from replicate.terrain import example_patch\n"
        "patch = example_patch(np.random.default_rng(0), hip_height=0.54)\n"
        "choice = load_planner('cnn').plan(patch, (20, 20), FootShape(0.0, 0.0))\n"
        "assert choice.feasible\n"
        "print('torch' in sys.modules)\n"
    )
    command = [sys.executable, "-c", code]
    run = subprocess.run(command, capture_output=True, text=True, cwd=project_root(), timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "False"
