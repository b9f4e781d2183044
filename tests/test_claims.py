"""Findings written by the results (issue 40): the wording rules, and a results.json whose
intervals are moved across zero renders the other wording into a README that the repository's
check then finds current."""

from __future__ import annotations

import copy
import json
import shutil

import pytest

from replicate.claims import (
    claims_markers,
    join,
    render_grip,
    render_network,
    render_study,
    render_walks,
    side,
    sides_phrase,
)
from replicate.paths import project_root
from replicate.results import readme_block, stale_readme_blocks, write_results_md

ROOT = project_root()
WORDS = {"below": "lower", "above": "higher", "zero": "no different"}


def _committed(profile: str) -> dict:
    return json.loads((ROOT / "figures" / profile / "results.json").read_text())


def test_side_and_phrases():
    assert (side(-2.0, -0.1), side(0.1, 2.0), side(-1.0, 1.0)) == ("below", "above", "zero")
    assert side(float("nan"), float("nan")) == "zero"  # undefined: no claim of a direction
    assert side(None, None) == "zero"  # NaN as JSON writes it
    assert join([]) == "" and join(["a"]) == "a" and join(["a", "b", "c"]) == "a, b and c"
    phrase = sides_phrase({"ball": "below", "flat": "zero", "soft": "below"}, WORDS)
    assert phrase == (
        "lower for ball and soft feet (intervals below zero); no different for flat feet "
        "(the interval holding zero)"
    )
    assert sides_phrase(dict.fromkeys(("ball", "flat", "soft"), "above"), WORDS).startswith(
        "higher for every foot"
    )


def test_the_network_claim_follows_the_unseen_feet_and_the_regret():
    results = copy.deepcopy(_committed("default"))
    network = results["05_rmse_heatmap"]["network"]
    network["unseen"]["rmse"] = network["test"]["rmse"] + 0.005
    network["unseen"]["accuracy"] = network["test"]["accuracy"]
    assert "score as well as the trained ones" in render_network(results)
    network["unseen"]["rmse"] = network["test"]["rmse"] + 0.4
    assert "score worse than the trained ones (+0.400 class" in render_network(results)
    for foot in ("ball", "flat", "soft"):
        network["regret"][foot]["zero-regret share"] = 0.3
    assert "zero on fewer than half of the test patches" in render_network(results)


def _move_across_zero(default: dict, study: dict) -> None:
    """Three intervals moved across zero: the CNN's ball-foot J_e at touchdown (now above), the
    CNN's soft-foot max |roll| difference (now above), the study's CNN ball-foot roll trend (now
    above)."""
    platform = default["06_platform_runs"]["platform"]
    for row in platform["steps"]:
        if (row["planner"], row["foot"], row["measure"]) == ("cnn", "ball", "j_e_touchdown"):
            row["low"], row["high"] = 0.5, 2.0
    for row in platform["differences"]:
        if (row["planner"], row["foot"]) == ("cnn", "soft"):
            row["max_abs_roll_deg_difference_ci95"] = [0.3, 1.1]
    for row in study["07_alpha_d_study"]["study"]["trend_per_doubling"]:
        if (row["foot"], row["planner"], row["measure"]) == ("ball", "cnn", "max_abs_roll_deg"):
            row["low"], row["high"] = 0.2, 0.9


def test_results_moved_across_zero_render_the_other_wording(tmp_path):
    default, study = _committed("default"), _committed("study")
    before = {"walks": render_walks(default), "study": render_study(study)}
    _move_across_zero(default, study)
    walks, trend = render_walks(default), render_study(study)
    assert "lower for every foot" in before["walks"]
    assert "higher for ball feet (the interval above zero)" in walks
    assert "more with soft feet in max |roll| over the whole run" in walks
    assert "leave the measured tilt as the baseline's" in before["walks"]
    assert "the measured tilt differs from the baseline's" in walks
    assert "up for the CNN with ball feet (the interval above zero)" in trend
    assert trend != before["study"]

    # The committed tree, its results replaced: rendered, every block is current again.
    shutil.copy(ROOT / "README.md", tmp_path / "README.md")
    for profile, data in (("default", default), ("study", study)):
        folder = tmp_path / "figures" / profile
        folder.mkdir(parents=True)
        (folder / "results.json").write_text(json.dumps(data))
    readme = (tmp_path / "README.md").read_text()
    assert stale_readme_blocks(readme, {"default": default, "study": study})  # stale now
    write_results_md("default", tmp_path)
    write_results_md("study", tmp_path)
    readme = (tmp_path / "README.md").read_text()
    assert stale_readme_blocks(readme, {"default": default, "study": study}) == []
    markers = claims_markers("walks", "figures/default/results.json")
    assert "higher for ball feet" in readme_block(readme, markers)


def test_a_claim_names_the_key_it_lacks():
    from replicate.results import readme_blocks

    renders = {begin: render for begin, _, render in readme_blocks("default")}
    walks = next(r for b, r in renders.items() if "claims:walks" in b)
    assert walks({"profile": "default"}).startswith("Not run: the results lack")
    with pytest.raises(KeyError):
        render_walks({})


def test_a_results_row_of_undefined_numbers_says_so():
    """A share without maps (NaN, JSON's null) renders "n/a", not an error (the smoke chain's)."""
    from replicate.results.format import interval_text

    assert interval_text([None, None, None]) == "n/a"
    assert interval_text([0.5, None, None]) == "0.50"
    assert interval_text([0.5, 0.1, 0.9]) == "0.50 [0.10, 0.90]"


def test_a_study_without_trends_or_high_alpha_d_arms_says_so():
    """The smoke chain's tiny study: no slope and no arm at alpha_d 35 or above renders "not
    measured", not an empty clause or a claim about no arms."""
    study = {"trend_per_doubling": [], "walks": 9, "walks_planned": 9, "summary": []}
    text = render_study({"07_alpha_d_study": {"study": study}})
    assert "changes: not measured (no slope)" in text and "From alpha_d 35 up" not in text
    assert ": ." not in text


def test_the_reach_criterion_at_alpha_d_35_follows_the_counts():
    """Issue 37's bound (the baseline's share of runs with any IK failure plus 10 points) is
    rendered from notebook 07's outcomes: 3 of 20 against 0 of 20 is above it, 2 of 20 within."""

    def arm(planner, alpha_d, k):
        return {
            "foot": "ball",
            "planner": planner,
            "alpha_d": alpha_d,
            "runs": 20,
            "ik_failed": k,
            "ik_failed_rate": k / 20,
        }

    outcomes = [
        arm("cnn", 35.0, 1),
        arm("oracle", 35.0, 3),
        arm("oracle", 70.0, 9),
        arm("baseline", float("nan"), 0),
    ]
    study = {
        "trend_per_doubling": [],
        "walks": 9,
        "walks_planned": 9,
        "summary": [],
        "outcomes": outcomes,
    }
    text = render_study({"07_alpha_d_study": {"study": study}})
    counts = "ball feet the CNN 1 of 20 and the exact oracle 3 of 20 against the baseline's 0 of 20"
    assert counts in text
    assert "above the baseline's share plus 10 points: the exact oracle with ball feet." in text
    outcomes[1] |= {"ik_failed": 2, "ik_failed_rate": 0.1}
    text = render_study({"07_alpha_d_study": {"study": study}})
    assert "every arm is within the baseline's share plus 10 points." in text
    study["outcomes"] = [{k: v for k, v in o.items() if not k.startswith("ik_")} for o in outcomes]
    assert "IK failure" not in render_study({"07_alpha_d_study": {"study": study}})


def test_the_first_notebooks_conclusions_follow_their_numbers():
    """Issue 39: notebooks 01-04 end with findings written from their own numbers."""
    from replicate.claims import (
        render_dataset,
        render_foot_model,
        render_rebalancing,
        render_training,
    )

    results = copy.deepcopy(_committed("default"))
    rebalancing = results["03_rebalancing"]["rebalancing"]
    assert f"into {rebalancing['classes']} classes" in render_rebalancing(results)
    rebalancing["sei"] = 0.95
    assert "0.95, higher than Table I's 0.90" in render_rebalancing(results)
    rebalancing["sei"] = 0.85
    assert "0.85, lower than Table I's 0.90" in render_rebalancing(results)
    cross = results["01_foot_model"]["fig4"]["cross_cost"]
    assert "every foot is lowest at its own choice" in render_foot_model(results)
    cross["soft"]["ball"] = cross["soft"]["soft"] / 2  # soft fits better at the ball's choice
    text = render_foot_model(results)
    assert "of ball and flat feet is lowest at its own choice, of soft feet not" in text
    dataset = results["02_dataset_synthesis"]["dataset"]
    assert f"{dataset['patches']:,} patches" in render_dataset(results)
    training = results["04_training"]["training"]
    assert "ended by its step budget" in render_training(results)
    training["stop_reason"] = "time budget"
    assert "the wall-time safety net" in render_training(results)


def test_every_notebook_ends_with_findings_from_its_numbers():
    for path in sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")):
        cells = json.loads(path.read_text())["cells"]
        last = "".join(cells[-1]["source"])
        assert cells[-1]["cell_type"] == "code" and "from replicate.claims import" in last, path
        assert "render_safely(" in last, path


def _grip_results() -> dict:
    """A small results section of notebook 08: two feet, one engine and mu, both grips."""

    def row(foot, grip, rho, low, high, cells=300):
        return {
            "foot": foot,
            "engine": "mujoco",
            "mu": 0.4,
            "cost": "j_e",
            "grip": grip,
            "cells": cells,
            "rho": rho,
            "rho_low": low,
            "rho_high": high,
        }

    return {
        "08_grip": {
            "checks": {
                "by_engine": {"mujoco": {"passed": 4, "checks": 4}},
                "failed": [],
                "cases_agreeing": 4,
                "cases": 4,
            },
            "survey": {
                "cells_per_foot": 300,
                "correlations": [
                    row("ball", "slide_ratio", 0.05, -0.06, 0.16),
                    row("flat", "slide_ratio", -0.2, -0.3, -0.1),
                    row("ball", "tip_moment_nm", None, None, None),
                    row("flat", "tip_moment_nm", 0.2, 0.1, 0.3),
                ],
            },
            "study": {"walks": 0, "walks_planned": 585, "differences": []},
        }
    }


def test_the_grip_claim_reads_both_grips_and_names_a_constant_one():
    """J_e against the slide ratio and against the tip moment, each from its own intervals; the
    ball's tip moment (0 at every cell) is named as constant, not as a relation or a shortfall of
    cells; an interval missing for want of cells is counted."""
    results = _grip_results()
    text = render_grip(results)
    slide, tip = text.split("J_e against the slide ratio")[1].split("J_e against the tip moment")
    assert "falls with J_e for flat (" in slide and "no relation for ball (" in slide
    assert "rises with J_e for flat (" in tip and "no relation" not in tip
    assert "the same at every cell for ball" in tip and "too few cells" not in text
    rows = results["08_grip"]["survey"]["correlations"]
    rows[3].update(rho_low=-0.35, rho_high=-0.05)
    rows[0].update(cells=2, rho=None, rho_low=None, rho_high=None)
    text = render_grip(results)
    assert "falls with J_e for flat (" in text.split("J_e against the tip moment")[1]
    assert "1 of 2 foot, engine and mu cases have too few cells" in text
