"""The repository stands on its own: no file refers to a path outside it, every document a reader
is pointed to lives in it, the docs cite code and tests that exist, and the README's numbers are
the committed results'."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest
from conftest import ROOT

import replicate.paper
from replicate.paths import reference_dir, reference_file
from replicate.profiles import get_profile
from replicate.results import README_BEGIN, readme_block, render_readme_summary

THIS = Path(__file__).resolve()
#: What is scanned: code, tests, notebooks, documents and build files.
SUFFIXES = (".md", ".py", ".ipynb")
NAMES = ("Makefile", "pyproject.toml")
EXTRA = (".ci/run",)
#: Never scanned: git-ignored or generated folders (see .gitignore).
SKIPPED = {".git", ".venv", "__pycache__", ".pytest_cache", ".ruff_cache", ".ipynb_checkpoints"}
SKIPPED_AT_ROOT = {"runs", "build"}

# The patterns are written so that this file does not match them itself.
OUTSIDE = (
    (re.compile(r"\.\./+shared\b"), "a folder beside the clone"),
    (re.compile(r"\bshared/(?:design|paper|style)\.md|\bshared/referenc[e]"), "a shared document"),
    (re.compile(r"/wor[k]/"), "the machine's work folder"),
    (re.compile(r"(?<![\w.~-])/(?:home|Users)/[A-Za-z0-9_.-]+"), "an absolute home path"),
    (re.compile(r"(?<![\w.~-])/roo[t]/"), "an absolute home path"),
)
#: A document's name in any text: ``docs/design.md``, ``../environment.md``, ``README.md``.
DOCUMENT = re.compile(r"(?<![\w/.-])((?:\.\./|\./)*[\w-]+(?:/[\w.-]+)*\.md)\b")
URL = re.compile(r"[a-z]+://\S+")
#: A markdown link's target.
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
TEST_REF = re.compile(r"(tests/test_\w+\.py)::(test_\w+)")
CODE_REF = re.compile(r"\b((?:src|notebooks|benchmarks)/[\w/.-]+\.(?:py|ipynb))")
PAPER_REF = re.compile(r"replicate\.paper\.([A-Z][A-Z0-9_]*)")


def scanned_files(root: Path) -> list[Path]:
    """Every code, test, notebook, document and build file of the checkout at ``root``."""
    found = []
    for folder, dirs, files in os.walk(root):
        here = Path(folder)
        rel = here.relative_to(root)
        keep = []
        for d in sorted(dirs):
            if d in SKIPPED or d.endswith(".egg-info"):
                continue
            if rel == Path(".") and d in SKIPPED_AT_ROOT:
                continue
            if rel == Path("figures") and d != "default":  # only the default's are committed
                continue
            keep.append(d)
        dirs[:] = keep
        for name in sorted(files):
            path = here / name
            if rel.parts[:1] == ("data",) and path.relative_to(root) != Path("data/README.md"):
                continue
            if name.endswith(SUFFIXES) or name in NAMES or str(path.relative_to(root)) in EXTRA:
                found.append(path)
    return found


def outside_references(root: Path) -> list[str]:
    """``file:line: text (why)`` for every reference to a path outside ``root``."""
    offenders = []
    for path in scanned_files(root):
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for pattern, why in OUTSIDE:
                for match in pattern.finditer(line):
                    rel = path.relative_to(root)
                    offenders.append(f"{rel}:{number}: {match.group(0)!r} ({why})")
    return offenders


def _inside(path: Path, root: Path) -> bool:
    try:
        path.resolve().relative_to(root.resolve())
    except ValueError:
        return False
    return True


def missing_documents(root: Path, skip: tuple[Path, ...] = ()) -> list[str]:
    """Documents (``*.md``) named anywhere that do not exist in the repository. A name resolves
    relative to the naming file, or to the root, or is a generated per-profile document that
    ``figures/default/`` holds (``results.md``). Files in ``skip`` are not read."""
    generated = {p.name for p in (root / "figures" / "default").glob("*.md")}
    missing = []
    for path in scanned_files(root):
        if path in skip:
            continue
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            urls = [m.span() for m in URL.finditer(line)]
            for match in DOCUMENT.finditer(line):
                name = match.group(1)
                if any(a <= match.start() < b for a, b in urls):
                    continue
                candidates = [path.parent / name, root / name]
                if any(c.is_file() and _inside(c, root) for c in candidates):
                    continue
                if "/" not in name and name in generated:
                    continue
                missing.append(f"{path.relative_to(root)}:{number}: {name}")
    return missing


def _slug(heading: str) -> str:
    """GitHub's anchor of a markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def broken_links(root: Path) -> list[str]:
    """Markdown links of the repository's documents whose target is not in the repository (or,
    for ``#anchor`` links, not a heading of the same document)."""
    broken = []
    for path in scanned_files(root):
        if path.suffix != ".md":
            continue
        text = path.read_text()
        anchors = {_slug(h) for h in re.findall(r"^#+ (.+)$", text, flags=re.M)}
        for target in LINK.findall(text):
            if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
                continue
            file_part, _, anchor = target.partition("#")
            if not file_part:
                if anchor not in anchors:
                    broken.append(f"{path.relative_to(root)}: #{anchor}")
                continue
            resolved = path.parent / file_part
            if not (resolved.exists() and _inside(resolved, root)):
                broken.append(f"{path.relative_to(root)}: {target}")
    return broken


def test_nothing_refers_to_a_path_outside_the_repository():
    offenders = outside_references(ROOT)
    assert not offenders, "paths outside the repository:\n" + "\n".join(offenders)


def test_the_scan_catches_outside_paths_and_missing_documents(tmp_path):
    """The checks can fail: a tree with each kind of outside reference is caught."""
    (tmp_path / "docs").mkdir()
    (tmp_path / "README.md").write_text(
        "See ../" + "sha" + "red/design.md and [the design](docs/design.md).\n"
    )
    (tmp_path / "docs" / "notes.md").write_text("[up](../../elsewhere.md) " + "/ho" + "me/me/x\n")
    (tmp_path / "code.py").write_text('PATH = "/wo' + "rk/shared/" + 'reference"\n')
    (tmp_path / "Makefile").write_text("include ../" + "sha" + "red/style.md\n")
    offenders = outside_references(tmp_path)
    assert len(offenders) >= 5
    assert {o.split(":")[0] for o in offenders} == {
        "README.md",
        "Makefile",
        "code.py",
        "docs/notes.md",
    }
    assert "README.md:1: docs/design.md" in missing_documents(tmp_path)
    assert broken_links(tmp_path) == [
        "README.md: docs/design.md",
        "docs/notes.md: ../../elsewhere.md",
    ]


def test_every_document_named_lives_in_the_repository():
    missing = missing_documents(ROOT, skip=(THIS,))  # this file's names are test fixtures
    assert not missing, "documents named but not in the repository:\n" + "\n".join(missing)


def test_markdown_links_resolve_inside_the_repository():
    broken = broken_links(ROOT)
    assert not broken, "broken links:\n" + "\n".join(broken)


def _docs() -> list[Path]:
    return [ROOT / "README.md", ROOT / "environment.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_docs_cite_tests_code_and_paper_numbers_that_exist():
    problems = []
    for doc in _docs():
        text = doc.read_text()
        for test_file, name in TEST_REF.findall(text):
            path = ROOT / test_file
            if not path.is_file() or f"def {name}(" not in path.read_text():
                problems.append(f"{doc.name}: {test_file}::{name}")
        for code in CODE_REF.findall(text):
            if not (ROOT / code).exists():
                problems.append(f"{doc.name}: {code}")
        for name in PAPER_REF.findall(text):
            if not hasattr(replicate.paper, name):
                problems.append(f"{doc.name}: replicate.paper.{name}")
    assert not problems, "cited but missing:\n" + "\n".join(problems)


def test_deviations_table_has_the_five_columns_on_every_row():
    lines = [
        line
        for line in (ROOT / "docs" / "deviations.md").read_text().splitlines()
        if line.startswith("| ")
    ]
    header = [c.strip() for c in lines[0].strip("|").split(" | ")]
    for column in ("the paper says", "we do", "why", "where in code", "which test"):
        assert column in header
    rows = lines[2:]
    assert len(rows) >= 20
    for row in rows:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", row.strip().strip("|"))]
        assert len(cells) == len(header) and all(cells), row
        test_cell = cells[header.index("which test")]
        assert test_cell == "none" or TEST_REF.search(test_cell), row


def test_readme_numbers_are_the_committed_results():
    """README's block is the render of the committed ``figures/default/results.json``: rerun
    ``write_results_md("default")`` (``make reproduce`` does) after the results change."""
    readme = (ROOT / "README.md").read_text()
    assert README_BEGIN in readme
    results = json.loads((ROOT / "figures" / "default" / "results.json").read_text())
    assert readme_block(readme) == render_readme_summary(results)


def test_readme_study_block_is_the_committed_study():
    """README's study block is the render of the committed ``figures/study/results.json``
    (``make study`` refreshes both)."""
    from replicate.results import README_STUDY_BEGIN, README_STUDY_END, render_readme_study

    readme = (ROOT / "README.md").read_text()
    results = json.loads((ROOT / "figures" / "study" / "results.json").read_text())
    block = readme_block(readme, (README_STUDY_BEGIN, README_STUDY_END))
    assert block == render_readme_study(results)


def test_readme_prose_on_the_study_is_the_committed_study():
    """Every claim of README's paragraph on the alpha_d study, against the committed
    ``figures/study/results.json`` (rewrite the paragraph when a rerun of notebook 07 fails it)."""
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert "both sides of the trade-off, for every foot and both planners" in readme
    study = json.loads((ROOT / "figures" / "study" / "results.json").read_text())
    study = study["07_alpha_d_study"]["study"]
    # "so the block says *stale* until `make study` reruns them"
    assert study["drawn_stale"] == ("so the block says *stale* until `make study`" in readme)
    assert "the oracle's max abs. roll shows no trend" in readme
    trend = {(r["foot"], r["planner"], r["measure"]): r for r in study["trend_per_doubling"]}
    for foot in ("ball", "flat", "soft"):
        for planner in ("cnn", "oracle"):
            assert trend[foot, planner, "step_j_e_touchdown"]["low"] > 0
            assert trend[foot, planner, "step_moved_share"]["high"] < 0
            roll = trend[foot, planner, "max_abs_roll_deg"]
            if (foot, planner) == ("ball", "oracle"):
                assert roll["low"] < 0 < roll["high"]
            elif foot == "ball":  # "the CNN's falls by under a degree per doubling"
                assert -1 < roll["slope"] and roll["high"] < 0
            else:
                assert roll["high"] < 0 and trend[foot, planner, "mean_speed_mps"]["low"] > 0
    for arm in study["summary"]:
        if arm["planner"] == "baseline":
            continue
        share = arm["crossed"] / arm["runs"]
        if arm["foot"] in ("flat", "soft") and arm["alpha_d"] in (5.0, 10.0):
            assert share < 0.5, arm
        if arm["alpha_d"] >= 35:
            if (arm["foot"], arm["planner"], arm["alpha_d"]) == ("flat", "oracle", 35.0):
                assert (arm["crossed"], arm["runs"]) == (16, 20) and "16 of 20" in readme
            else:
                assert share >= 0.9, arm


def test_readme_prose_on_the_networks_errors_is_the_committed_confusion_matrix():
    """README's "about two thirds of the squared test error is at the feasibility border" and
    "9 % for the released model", against the committed confusion matrices and results.json's
    ``network.test.border_error_share`` (issue 27's metric)."""
    import numpy as np
    import pandas as pd

    from replicate.evaluate import metrics_from_confusion

    readme = " ".join((ROOT / "README.md").read_text().split())
    assert "About two thirds of the squared test error is at the feasibility border" in readme
    ours = pd.read_csv(ROOT / "figures" / "default" / "confusion_test.csv", index_col=0)
    assert 0.60 <= metrics_from_confusion(ours.to_numpy()).border_error_share <= 0.72
    released = np.loadtxt(
        reference_file("released_model_test_confusion_matrix.csv", ROOT), delimiter=","
    )
    share = metrics_from_confusion(released).border_error_share
    assert f"{share * 100:.0f} % for the released" in readme
    # the same metrics as results.json records them (notebook 05), and "On the feasible cells the
    # network is about half as often exactly right as the released model"
    network = json.loads((ROOT / "figures" / "default" / "results.json").read_text())
    network = network["05_rmse_heatmap"]["network"]
    assert 0.60 <= network["test"]["border_error_share"] <= 0.72
    assert round(network["released"]["border_error_share"] * 100) == round(share * 100)
    assert "about half as often exactly right as the released model" in readme
    ratio = network["test"]["feasible_accuracy"] / network["released"]["feasible_accuracy"]
    assert 0.4 <= ratio <= 0.6, ratio
    # "The unseen feet score close to the trained ones (... RMSE within 0.1 class and accuracy
    # within 0.01 of the trained feet's)"
    assert "RMSE within 0.1 class and accuracy within 0.01 of the trained feet's" in readme
    assert abs(network["unseen"]["rmse"] - network["test"]["rmse"]) <= 0.1
    assert abs(network["unseen"]["accuracy"] - network["test"]["accuracy"]) <= 0.01


def test_readme_prose_on_the_planners_offline_is_the_committed_results():
    """README's "the CNN planner puts each foot where ... `J_e` is lower than at the point-contact
    baseline's choice, for ball, flat and soft feet", "the exact oracle ... does better still for
    ball and flat feet; for soft feet the CNN's mean J_e is no higher than the oracle's" (mean J_e
    per foot, notebook 05) and "the foothold regret ... is zero on most test patches, and the
    chosen cell is the optimum's" (the regret table), against the committed
    ``figures/default/results.json``."""
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert "is lower than at the point-contact baseline's choice, for ball, flat and soft" in readme
    assert "does better still for ball and flat feet; for soft feet the CNN's mean" in readme
    assert "is zero on most test patches, and the chosen cell is the optimum's" in readme
    results = json.loads((ROOT / "figures" / "default" / "results.json").read_text())
    offline = results["05_rmse_heatmap"]["offline"]
    regret = results["05_rmse_heatmap"]["network"]["regret"]
    for foot in ("ball", "flat", "soft"):
        j_e = {planner: offline[planner][foot]["J_e_mean"] for planner in offline}
        assert j_e["cnn"] < j_e["baseline"], (foot, j_e)
        if foot == "soft":
            assert j_e["cnn"] <= j_e["oracle"], (foot, j_e)
        else:
            assert j_e["oracle"] < j_e["cnn"], (foot, j_e)
        assert regret[foot]["zero-regret share"] > 0.5, foot
        assert regret[foot]["median distance [m]"] == 0.0, foot


def _side(low: float, high: float) -> str:
    """Where a 95 % interval lies: "below" zero, "above" zero, or it holds "zero"."""
    return "below" if high < 0 else "above" if low > 0 else "zero"


def test_readme_prose_on_the_platform_runs_is_the_committed_walks():
    """Each bullet of README's "What the walks found" against notebook 06's intervals in the
    committed ``figures/default/results.json`` (the per-step table ``steps``, the whole-run and
    first-metre differences ``differences``, the foothold table and the crossing counts)."""
    readme = " ".join((ROOT / "README.md").read_text().split())
    results = json.loads((ROOT / "figures" / "default" / "results.json").read_text())
    platform = results["06_platform_runs"]["platform"]
    feet = ("ball", "flat", "soft")
    steps = {(s["planner"], s["foot"], s["measure"]): s for s in platform["steps"]}
    step = {key: _side(s["low"], s["high"]) for key, s in steps.items()}
    moved = {(o["planner"], o["foot"]): o for o in platform["foothold_offsets"]}
    tilt = {}
    for row in platform["differences"]:
        for key, value in row.items():
            if key.endswith("_difference_ci95"):
                tilt[row["planner"], row["foot"], key] = _side(*value)

    # "The exact oracle moves about half of the footholds or more by over 3 cm, and its walking
    # foot lands where its analytic cost J_e is lower than the baseline's, for every foot, with
    # intervals that exclude zero."
    assert "The exact oracle moves about half of the footholds or more by over 3 cm" in readme
    for foot in feet:
        assert moved["oracle", foot]["moved_share"] >= 0.45, foot
        assert step["oracle", foot, "j_e_touchdown"] == "below", foot
        # "The CNN moves fewer feet"
        assert moved["cnn", foot]["moved_share"] < moved["oracle", foot]["moved_share"], foot
    # "its `J_e` at touchdown is lower than the baseline's for every foot (intervals exclude
    # zero)"
    assert "its `J_e` at touchdown is lower than the baseline's for every foot (intervals" in readme
    cnn_j_e = {foot: step["cnn", foot, "j_e_touchdown"] for foot in feet}
    assert set(cnn_j_e.values()) == {"below"}, cnn_j_e

    # "Ours (CNN) minus the baseline in max |roll| and |pitch| lies within the seed-to-seed spread
    # for every foot, over the whole run and over the first metre (every interval includes zero),
    # and so does the tilt residual per stance, for the oracle too."
    assert "(every interval includes zero), and so does the tilt residual per stance" in readme
    for foot in feet:
        for planner in ("cnn", "oracle"):
            assert step[planner, foot, "tilt_residual_deg"] == "zero", (planner, foot)
        for key in [k for k in tilt if k[:2] == ("cnn", foot)]:
            assert tilt[key] == "zero", key
    # "The exact oracle ... tilts the base *more* than the baseline with soft feet (max |pitch|,
    # whole run and first metre: intervals above zero ...): its soft-foot footholds lie higher
    # than the nominals on average"
    assert "tilts the base *more* than the baseline with soft feet (max |pitch|" in readme
    for window in ("", "_1m"):
        assert tilt["oracle", "soft", f"max_abs_pitch_deg{window}_difference_ci95"] == "above"
    assert moved["oracle", "soft"]["height_change_m"] > 0

    # "The oracle's soft-foot stances and the CNN's flat-foot stances slip less than the
    # baseline's (intervals below zero), and both planners' ball-foot stances slightly more (above
    # zero); the CNN's soft-foot and the oracle's flat-foot slips do not differ from the
    # baseline's."
    assert "The oracle's soft-foot stances and the CNN's flat-foot stances slip less" in readme
    assert "the CNN's soft-foot and the oracle's flat-foot slips do not differ" in readme
    slip = {(p, foot): step[p, foot, "slip_m"] for p in ("cnn", "oracle") for foot in feet}
    assert slip == {
        ("oracle", "soft"): "below",
        ("cnn", "flat"): "below",
        ("oracle", "ball"): "above",
        ("cnn", "ball"): "above",
        ("cnn", "soft"): "zero",
        ("oracle", "flat"): "zero",
    }, slip

    # "Nearly every run crosses the 2.5 m (one oracle run with flat feet falls ...)"
    assert "Nearly every run crosses the 2.5 m (one oracle run with flat feet falls" in readme
    failed = {
        (row["planner"], row["foot"]): row["falls"] + row["stuck"]
        for row in platform["summary"]
        if row["falls"] + row["stuck"]
    }
    assert failed == {("oracle", "flat"): 1}, failed


def _ablation_module(monkeypatch):
    """``benchmarks/ablation_train.py`` as a module (its one-thread setting undone afterwards)."""
    import importlib.util

    from replicate.environ import ONE_THREAD

    for name in ONE_THREAD:  # restored at teardown: the import sets them for its own process
        monkeypatch.setenv(name, os.environ.get(name, ""))
    spec = importlib.util.spec_from_file_location(
        "ablation_train", ROOT / "benchmarks" / "ablation_train.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_full_budget_ablation_table_is_its_committed_runs(monkeypatch):
    """``figures/default/ablation_train.md``'s full-budget table is the render of the committed
    ``ablation_train_full.json`` (``benchmarks/ablation_train.py --publish`` writes both), each
    run a lever of the script trained at the ``default`` budget, once per seed."""
    from replicate.train import TrainConfig

    ablation = _ablation_module(monkeypatch)
    folder = ROOT / "figures" / "default"
    committed = json.loads((folder / "ablation_train_full.json").read_text())
    runs = committed["runs"]
    block = ablation.published_block(runs, committed["labels"])
    assert block in (folder / "ablation_train.md").read_text()
    assert {r["variant"] for r in runs} <= set(ablation.LEVERS)  # the seeds column says how many
    steps = TrainConfig.from_profile("default").train_steps
    assert all(r["budget"] == "full" and r["train_steps"] == steps for r in runs)
    assert len({(r["variant"], r["seed"]) for r in runs}) == len(runs)


def test_readme_prose_on_the_ablation_is_the_committed_runs():
    """Every claim of README's sentences on the full-budget ablation (issue 27), against the
    committed ``figures/default/ablation_train_full.json`` (rewrite them when a rerun fails it)."""
    import numpy as np

    readme = " ".join((ROOT / "README.md").read_text().split())
    assert "none brings the test RMSE to 1.2 or every foot below 1.4" in readme
    assert "The distance term at 0.05 scored the lowest RMSE" in readme
    assert "the `default` profile now trains with it" in readme
    assert get_profile("default").distance_loss == 0.05
    committed = json.loads((ROOT / "figures" / "default" / "ablation_train_full.json").read_text())
    runs = {}
    for run in committed["runs"]:
        runs.setdefault(run["variant"].split(":")[0], {})[run["seed"]] = run

    def mean(variant: str, key: str) -> float:
        return float(np.mean([r[key] for r in runs[variant].values()]))

    assert all(r["rmse"] > 1.2 for seeds in runs.values() for r in seeds.values())
    for variant in runs:
        assert max(mean(variant, "worst_trained_rmse"), mean(variant, "worst_unseen_rmse")) > 1.4
    default, distance = runs["default"], runs["distance term 0.05"]
    assert len(default) >= 2 and len(distance) >= 2
    assert min(runs, key=lambda v: mean(v, "rmse")) == "distance term 0.05"
    assert max(r["rmse"] for r in distance.values()) < min(r["rmse"] for r in default.values())
    for key in ("border_error_share", "regret_mean"):
        assert mean("distance term 0.05", key) < mean("default", key)
    assert mean("equal class weights", "infeasible_recall") > mean("default", "infeasible_recall")
    assert mean("equal class weights", "feasible_rmse") > mean("default", "feasible_rmse")
    recalibrated = runs["default + BatchNorm recalibration (200 batches)"]
    assert len(recalibrated) >= 2
    assert all(recalibrated[s]["rmse"] > default[s]["rmse"] for s in recalibrated)
    labels = committed["labels"]
    border = labels["default"]
    assert f"on average {border['step_to_infeasible_mean']:.1f} classes below" in readme
    assert f"({100 * border['step_to_infeasible_ge_8']:.0f} % of those cells 8 or more" in readme
    for ramp, variant in (("0.04", "margin ramp 4 cm"), ("0.08", "margin ramp 8 cm")):
        step = labels[f"margin_scale {ramp}"]["step_to_infeasible_mean"]
        assert abs(step - labels["default"]["step_to_infeasible_mean"]) < 0.5
        assert mean(variant, "border_error_share") >= mean("default", "border_error_share")


def test_reference_files_are_in_the_repository_and_a_missing_one_is_named(tmp_path, monkeypatch):
    monkeypatch.delenv("REPLICATE_REFERENCE", raising=False)
    assert reference_dir(ROOT) == ROOT / "reference"
    for name in ("released_model_test_confusion_matrix.csv", "released_model_metadata.json"):
        assert reference_file(name, ROOT).is_file()
        assert name in (ROOT / "reference" / "README.md").read_text()
    with pytest.raises(FileNotFoundError, match=r"released_model_metadata\.json.*reference"):
        reference_file("released_model_metadata.json", tmp_path)


def test_write_results_md_refreshes_only_the_readme_block_and_only_for_default(tmp_path):
    from replicate.results import README_END, write_results_md

    results = json.loads((ROOT / "figures" / "default" / "results.json").read_text())
    for profile in ("default", "smoke"):
        folder = tmp_path / "figures" / profile
        folder.mkdir(parents=True)
        (folder / "results.json").write_text(json.dumps(results))
    before = f"# Title\n\nprose 1\n\n{README_BEGIN}\nstale\n{README_END}\n\nprose 2\n"
    readme = tmp_path / "README.md"
    readme.write_text(before)
    write_results_md("smoke", tmp_path)
    assert readme.read_text() == before  # only the default profile's numbers go to the README
    write_results_md("default", tmp_path)
    after = readme.read_text()
    assert readme_block(after) == render_readme_summary(results)
    assert after.startswith(f"# Title\n\nprose 1\n\n{README_BEGIN}\n")
    assert after.endswith(f"{README_END}\n\nprose 2\n") and "stale" not in after
    write_results_md("default", tmp_path)
    assert readme.read_text() == after  # idempotent
    assert "not run" in render_readme_summary({"profile": "default"})
    # The study's block is the study profile's, and only that block changes.
    from replicate.results import README_STUDY_BEGIN, README_STUDY_END, render_readme_study

    readme.write_text(after + f"\n{README_STUDY_BEGIN}\nstale\n{README_STUDY_END}\n")
    study = json.loads((ROOT / "figures" / "study" / "results.json").read_text())
    folder = tmp_path / "figures" / "study"
    folder.mkdir(parents=True)
    (folder / "results.json").write_text(json.dumps(study))
    write_results_md("study", tmp_path)
    text = readme.read_text()
    assert readme_block(text) == render_readme_summary(results)
    assert readme_block(text, (README_STUDY_BEGIN, README_STUDY_END)) == render_readme_study(study)


def test_every_module_names_its_public_api():
    """Every module of the package but entry points declares ``__all__`` (issue 39), and every
    name it lists exists: what a user may import is said, not guessed."""
    import ast

    missing = []
    for path in sorted((ROOT / "src" / "replicate").rglob("*.py")):
        if path.name in ("__init__.py", "__main__.py"):
            continue
        tree = ast.parse(path.read_text())
        declared = [
            node
            for node in tree.body
            if isinstance(node, ast.Assign)
            and any(getattr(t, "id", None) == "__all__" for t in node.targets)
        ]
        if not declared:
            missing.append(str(path.relative_to(ROOT)))
            continue
        defined = (
            {n.name for n in tree.body if isinstance(n, ast.FunctionDef | ast.ClassDef)}
            | {
                t.id
                for n in tree.body
                if isinstance(n, ast.Assign | ast.AnnAssign)
                for t in (n.targets if isinstance(n, ast.Assign) else [n.target])
                if isinstance(t, ast.Name)
            }
            | {
                (a.asname or a.name).split(".")[0]
                for n in tree.body
                if isinstance(n, ast.Import | ast.ImportFrom)
                for a in n.names
            }
        )
        names = ast.literal_eval(declared[0].value)
        unknown = sorted(set(names) - defined)
        assert not unknown, f"{path.relative_to(ROOT)}: __all__ lists undefined {unknown}"
    assert not missing, f"modules without __all__: {missing}"
