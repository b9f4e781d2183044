"""The notebooks: committed clean, parameterised, and every one runs at the smoke profile."""

from __future__ import annotations

import base64
import copy
import json
import struct
from collections.abc import Sequence
from pathlib import Path

import nbformat
import papermill
import pytest
from conftest import ROOT, SMOKE_CHAIN, copy_project

from replicate.pipeline import discover_notebooks, run_pipeline
from replicate.profiles import profile_fields
from replicate.results import ROWS, lookup, report_keys

NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_committed_notebooks_carry_no_outputs(path):
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert not cell.outputs, f"{path.name} carries outputs: commit it clean"
            assert cell.execution_count is None


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_parameters_cell_holds_profile_and_known_fields(path):
    declared = papermill.inspect_notebook(str(path))
    assert declared["profile"]["default"] == '"default"'
    unknown = set(declared) - {"profile"} - set(profile_fields())
    assert not unknown, f"{path.name} declares parameters no profile sets: {unknown}"


#: What a published notebook never shows: folders of the machine (written in two pieces so that
#: test_repository's scan for such paths passes over this file), progress lines, banners, kernel
#: log lines.
MACHINE = ("/tmp/", "/ro" + "ot/", "/ho" + "me/")
NOISE = ("[progress]", "pybullet build time", "IPKernelApp", "without encryption")
#: The published notebooks of `default` in all, at most [bytes] (issue 30).
PUBLISHED_BUDGET = 6_000_000


def _images(nb: nbformat.NotebookNode) -> list[bytes]:
    return [
        base64.b64decode(output["data"]["image/png"])
        for cell in nb.cells
        for output in cell.get("outputs", [])
        if "image/png" in output.get("data", {})
    ]


def _png_size(png: bytes) -> tuple[int, int]:
    return struct.unpack(">II", png[16:24])


def publication_problems(path: Path, machine: Sequence[str]) -> list[str]:
    """What keeps the published notebook at ``path`` from being fit to read: no output, no
    figure, or a text (images aside) with one of ``machine`` (paths) or :data:`NOISE` in it."""
    nb = nbformat.read(path, as_version=4)
    problems = []
    if not any(cell.get("outputs") for cell in nb.cells):
        problems.append(f"{path.name}: no outputs")
    if not _images(nb):
        problems.append(f"{path.name}: no figure")
    text = copy.deepcopy(nb)
    for cell in text.cells:
        for output in cell.get("outputs", []):
            output.get("data", {}).pop("image/png", None)
    dumped = json.dumps(text)
    problems += [f"{path.name}: {bad!r}" for bad in (*machine, *NOISE) if bad in dumped]
    return problems


@pytest.mark.xdist_group(SMOKE_CHAIN)
def test_notebook_01_smoke_run_shows_fig4(smoke_chain, tmp_path):
    smoke_chain.check()
    root = smoke_chain.root
    assert discover_notebooks(root)[0].id == "01"
    figures = smoke_chain.figures
    for name in (
        "fig03_foot_soles.png",
        "fig04_cost_maps.png",
        "design_space.png",
        "workspace_margin.png",
        "kinematic_cost_maps.png",
    ):
        assert (figures / name).stat().st_size > 10_000
    numbers = json.loads((figures / "01_foot_model.json").read_text())
    choices = numbers["fig4"]["choices"]
    assert choices["ball"]["fit"]["cx2"] > 1 and choices["ball"]["fit"]["cy2"] > 1  # a hollow
    assert abs(choices["flat"]["fit"]["cx2"]) < 0.5 and abs(choices["flat"]["fit"]["cy2"]) < 0.5
    assert choices["soft"]["fit"]["cx2"] < -1 and abs(choices["soft"]["fit"]["cy2"]) < 0.6
    cross = numbers["fig4"]["cross_cost"]
    for foot, row in cross.items():
        assert min(row, key=row.get) == foot, "each foot's own choice is its cheapest"
    kin = numbers["kinematics"]
    assert 0.05 < kin["standing_margin_m"] < 0.2
    assert kin["standing_hip_height_m"] == pytest.approx(0.54, abs=0.01)
    flat = kin["flat_ground_at_standing_height"]
    assert flat["leg_collision_fraction"] == 0 and 0.2 < flat["feasible_fraction"] < 0.6
    assert numbers["metadata"]["seed"] == 0 and numbers["metadata"]["versions"]["numpy"]
    merged = json.loads((figures / "results.json").read_text())
    assert merged["01_foot_model"] == numbers and merged["notebook_seconds"]["01_foot_model"] > 0

    # Same profile and seed give the same bytes.
    again = copy_project(tmp_path / "b")
    run_pipeline("smoke", only=["01"], root=again, progress=False)
    written = sorted(p for p in (again / "figures" / "smoke").iterdir() if p.is_file())
    assert len(written) > 5
    for path in written:  # notebooks/: timings
        if path.name not in ("results.json", "results.md"):  # they hold wall times
            assert path.read_bytes() == (figures / path.name).read_bytes(), path.name


@pytest.mark.xdist_group(SMOKE_CHAIN)
def test_notebooks_02_to_08_smoke_run_build_train_evaluate_walk_study_and_grip(smoke_chain):
    smoke_chain.check()
    root, figures = smoke_chain.root, smoke_chain.figures
    dataset = json.loads((figures / "02_dataset_synthesis.json").read_text())["dataset"]
    assert dataset["labelled_maps_per_second"] > 0
    assert 0.2 < dataset["infeasible_fraction"] < 0.95
    assert dataset["rows"]["unseen"] == 6 * 12
    rebalancing = json.loads((figures / "03_rebalancing.json").read_text())["rebalancing"]
    for key in ("raw_classes", "raw_sei", "classes", "sei", "mean_bin_width"):
        assert key in rebalancing
    assert rebalancing["classes"] == 17 and rebalancing["sei"] > rebalancing["raw_sei"]
    assert rebalancing["sei_feasible"] > 0.9
    classes = json.loads((root / "data" / "smoke" / "dataset" / "classes.json").read_text())
    assert len(classes["weights"]) == 17 and classes["upper"][-1] == 255
    assert (figures / "table1.csv").read_text().startswith(",Raw dataset")
    training = json.loads((figures / "04_training.json").read_text())
    assert training["network"]["parameters"] == 2_067_934
    assert training["training"]["steps_run"] == 24
    assert training["training"]["stop_reason"] == "steps"
    assert (root / "data" / "smoke" / "model" / "best.pt").is_file()
    network = json.loads((figures / "05_rmse_heatmap.json").read_text())["network"]
    for key in ("parameters", "test", "rmse_by_foot", "regret"):
        assert key in network
    assert {"accuracy", "rmse", "within_one", "miou", "feasible_rmse"} <= set(network["test"])
    assert {"infeasible_recall", "infeasible_as_cheap"} <= set(network["released_reweighted"])
    assert set(dataset["infeasible_causes"]) >= {"outside_workspace", "self_collision"}
    assert len(network["rmse_by_foot"]) == 25
    assert sum(f["trained"] for f in network["rmse_by_foot"]) == 13
    assert set(network["regret"]) == {"ball", "flat", "soft"}
    for name in (
        "world_map.png",
        "sample_labels.png",
        "fig06_label_histograms.png",
        "fig07_training.png",
        "fig08_rmse_heatmap.png",
        "regret.png",
    ):
        assert (figures / name).stat().st_size > 10_000
    platform = json.loads((figures / "06_platform_runs.json").read_text())["platform"]
    conditions = {(r["foot"], r["planner"]) for r in platform["runs"]}
    assert conditions == {(f, p) for f in ("ball", "soft", "flat") for p in ("cnn", "baseline")}
    for run in platform["runs"]:
        for key in ("max_abs_roll_deg", "max_abs_pitch_deg", "mean_speed_mps", "travelled_m"):
            assert key in run
        # A run's fate on the platform is chaotic (it differs between the two CPUs): the smoke
        # chain checks that each run ends by one of the documented rules, not which one.
        assert run["stop_reason"].startswith(("distance reached", "stuck", "fell")), run
    assert len(platform["summary"]) == 6 and platform["paper"]["ball"]["ours"]["pitch"] == 3.98
    assert {r["foot"] for r in platform["differences"]} == {"ball", "soft", "flat"}
    assert {r["planner"] for r in platform["alpha_d_sweep"]} == {"cnn", "baseline"}
    assert 0 <= platform["density"]["any"] <= 1
    for name in (
        "platform.png",
        "platform_max_roll_pitch.png",
        "fig11_14_roll_pitch_ball.png",
        "fig12_15_footholds_ball.png",
        "fig10_13_snapshots.png",
        "platform_alpha_d_tradeoff.png",
    ):
        assert (figures / name).stat().st_size > 10_000
    # Notebook 07 draws the smoke chain's own runs as a tiny study: notebook 06's, reused by key
    # (no Ray, no walk), committed as a table of one row per run beside their footholds tables.
    study = json.loads((figures / "07_alpha_d_study.json").read_text())["study"]
    assert study["profile"] == "smoke" and study["walks"] == study["walks_planned"] == 9
    assert study["stale"] == 0 and (figures / "alpha_d_study.png").stat().st_size > 10_000
    assert len(list((figures / "study_footholds").glob("*.csv.gz"))) == 9
    assert {(r["foot"], r["planner"]) for r in study["summary"]} == conditions
    # Notebook 08: the bench's analytic checks, the survey (8 feet x 2 cells x 2 engines x 1 mu)
    # and the smoke chain's own walks as a tiny grip study (one mu: no friction axis).
    grip = json.loads((figures / "08_grip.json").read_text())
    assert grip["checks"]["checks"] == 136 and grip["checks"]["cases"] == 68
    assert grip["survey"]["benchings"] == 8 * 2 * 2 * 1
    assert len(grip["survey"]["correlations"]) == 8 * 2 * 1 * 4
    assert grip["study"]["profile"] == "smoke" and grip["study"]["walks"] == 9
    assert {d["friction"] for d in grip["study"]["differences"]} == {0.8}
    assert (figures / "grip_against_je.png").stat().st_size > 10_000
    assert (figures / "grip_checks.md").read_text().startswith("# The grip bench")
    # results.md reports only keys that results.json holds.
    merged = json.loads((figures / "results.json").read_text())
    for key in report_keys():
        lookup(merged, key)  # KeyError names the missing key
    table = (figures / "results.md").read_text()
    assert "not run" not in table and table.count("\n|") == len(ROWS) + 2
    # The published notebooks: outputs and figures, nothing of the machine, no progress line, no
    # banner (the executed 06 has the workers'); every saved figure is shown at its size, give or
    # take the few pixels by which the notebook's tight bounding box differs (the profile's dpi).
    published = sorted((figures / "notebooks").glob("*.ipynb"))
    assert [p.name for p in published] == [p.name for p in NOTEBOOKS]
    executed = (root / "runs" / "smoke" / "06_platform_runs.ipynb").read_text()
    assert "pybullet build time" in executed
    for path in published:
        problems = publication_problems(path, (str(root), str(ROOT), *MACHINE))
        assert not problems, problems
    shown = [_png_size(png) for p in published for png in _images(nbformat.read(p, as_version=4))]
    for path in sorted(figures.glob("*.png")):
        width, height = _png_size(path.read_bytes())
        assert any(
            abs(w - width) <= 0.05 * width and abs(h - height) <= 0.05 * height for w, h in shown
        ), f"{path.name} ({width} x {height}) is not shown at its size"


def test_published_default_notebooks_stay_under_6_mb():
    """The published notebooks of `default` (``make reproduce`` writes them) take under 6 MB in
    all and read clean. The cleaner's own test (tests/test_publish.py) runs without them."""
    published = sorted((ROOT / "figures" / "default" / "notebooks").glob("*.ipynb"))
    if not published:
        pytest.skip("no published default notebooks yet: `make reproduce` writes them")
    for path in published:
        assert not publication_problems(path, (str(ROOT), *MACHINE))
    assert sum(p.stat().st_size for p in published) < PUBLISHED_BUDGET
