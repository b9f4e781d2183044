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


def test_readme_findings_are_the_committed_results():
    """Every generated README block, the tables and the findings of ``replicate.claims``, is the
    render of the committed ``results.json`` of its profile (``write_results_md`` refreshes
    them; ``make reproduce`` and ``make study`` do): no finding is hand-written."""
    from replicate.claims import CLAIMS
    from replicate.results import stale_readme_blocks

    readme = (ROOT / "README.md").read_text()
    results = {
        profile: json.loads((ROOT / "figures" / profile / "results.json").read_text())
        for profile in ("default", "study")
    }
    # The grip study's results exist once `make grip` has run: until then its blocks say so.
    grip = ROOT / "figures" / "grip" / "results.json"
    results["grip"] = json.loads(grip.read_text()) if grip.is_file() else {}
    assert stale_readme_blocks(readme, results) == []
    for profile, blocks in CLAIMS.items():
        for name in blocks:
            assert f"<!-- claims:{name}:begin" in readme, (profile, name)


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


def test_readme_prose_on_the_ablation_is_written_by_the_committed_runs():
    """README's sentences on the full-budget ablation (issue 27) are the render of the committed
    ``figures/default/ablation_train_full.json`` (issue 40), and the words follow the numbers."""
    import copy

    from replicate.claims import FILE_CLAIMS, claims_markers, render_ablation

    path, render = FILE_CLAIMS["default"]["ablation"]
    committed = json.loads((ROOT / path).read_text())
    block = readme_block((ROOT / "README.md").read_text(), claims_markers("ablation", path))
    assert block == render(committed)
    moved = copy.deepcopy(committed)
    runs = moved["runs"]

    def of(variant: str) -> list[dict]:
        return [r for r in runs if r["variant"].split(":")[0] == variant]

    recalibrated = of("default + BatchNorm recalibration (200 batches)")
    defaults = {r["seed"]: r for r in of("default")}
    recalibrated[0]["rmse"] = defaults[recalibrated[0]["seed"]]["rmse"] - 0.1
    for run in of("equal class weights"):
        run["feasible_rmse"] = 0.1
    for run in of("margin ramp 8 cm"):
        run["rmse"] = 1.1
    text = render_ablation(moved, distance_loss=0.01)
    assert "worse on 1 of 2 seeds" in text
    assert "and lowered the feasible cells' RMSE" in text
    assert "margin ramp 8 cm bring the test RMSE to 1.2" in text
    assert "The margin ramp 8 cm scored the lowest mean test RMSE" in text
    assert "trains with a distance term of 0.01" not in text  # the best is not a distance term
    text = render_ablation(committed, distance_loss=0.01)
    assert "the `default` profile trains with a distance term of 0.01" in text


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


def test_the_cnn_planning_table_is_its_committed_runs(monkeypatch):
    """``figures/default/ablation_cnn_planning.md`` is the render of the committed
    ``ablation_cnn_planning.json`` (``benchmarks/ablation_cnn_planning.py score`` writes both),
    every run a variant and seed of the script, at most once, each with the weights' digest."""
    import importlib.util
    import sys

    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location(
        "ablation_cnn_planning", ROOT / "benchmarks" / "ablation_cnn_planning.py"
    )
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "ablation_cnn_planning", module)
    spec.loader.exec_module(module)
    folder = ROOT / "figures" / "default"
    runs = json.loads((folder / "ablation_cnn_planning.json").read_text())["runs"]
    assert (folder / "ablation_cnn_planning.md").read_text() == module.render_table(runs)
    assert {r["variant"] for r in runs} <= set(module.VARIANTS)
    assert len({(r["variant"], r["seed"]) for r in runs}) == len(runs)
    assert all(len(r["model_sha256"]) == 64 and set(r["rules"]) == set(module.RULES) for r in runs)


def _import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports, at the top or inside a function (importing
    ``a.b.c`` imports the packages ``a`` and ``a.b`` too, but for a module's own packages)."""
    import ast

    src = ROOT / "src"
    modules = {}
    for path in (src / "replicate").rglob("*.py"):
        parts = list(path.relative_to(src).with_suffix("").parts)
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path

    def resolve(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                targets = [f"{node.module}.{alias.name}" for alias in node.names]
            else:
                continue
            for target in targets:
                found = resolve(target) if target.startswith("replicate") else None
                if found is None or found == name:
                    continue
                graph[name].add(found)
                pieces = found.split(".")
                for k in range(1, len(pieces)):
                    package = ".".join(pieces[:k])
                    if package in modules and not name.startswith(package + "."):
                        graph[name].add(package)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_two_modules_import_each_other():
    """Issue 40: no module of the package imports another that imports it back, directly or
    through others, at the top or inside a function."""
    assert _cycles(_import_graph()) == []
    # The check sees a cycle where there is one, a function-level import included.
    graph = _import_graph()
    graph["replicate.backends"].add("replicate.export")
    assert ["replicate.backends", "replicate.export"] in _cycles(graph)


def test_no_module_of_the_package_is_over_500_lines():
    """Issue 40: modules with one job, each under about 500 lines."""
    long = {
        str(path.relative_to(ROOT)): n
        for path in (ROOT / "src" / "replicate").rglob("*.py")
        if (n := len(path.read_text().splitlines())) > 500
    }
    assert not long, f"modules over 500 lines: {long}"


#: The package's imports inside a function, each with why it is not at the top (issue 40: no
#: import inside a function that hides a dependency). (module, function) -> the reason.
DEFERRED_IMPORTS = {
    ("replicate/contact/__main__.py", "main"): "the command's --help without PyBullet",
    ("replicate/contact/__main__.py", "submit"): "Ray and PyTorch only when a survey is run",
    ("replicate/contact/__main__.py", "ray_submit"): "Ray and PyTorch only when a survey is run",
    ("replicate/contact/bench.py", "make_bench"): "each engine imported when a bench asks for it",
    ("replicate/contact/survey.py", "survey_inputs"): "PyTorch, for a profile's network",
    ("replicate/plan.py", "plan_patch"): "the CNN on NumPy and ONNX Runtime alone",
    ("replicate/planner/cnn.py", "from_checkpoint"): "PyTorch, when a network is loaded",
    ("replicate/planner/cnn.py", "onnx_planner"): "PyTorch's exporter, when a file is stale",
    ("replicate/planner/oracle.py", "from_checkpoint"): "PyTorch's loader, for a checkpoint",
    ("replicate/study/__main__.py", "main"): "the command's --help without PyTorch",
}


def test_the_package_defers_only_the_imports_it_says_why():
    import ast

    found = set()
    for path in (ROOT / "src" / "replicate").rglob("*.py"):
        for function in ast.walk(ast.parse(path.read_text())):
            if not isinstance(function, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for node in ast.walk(function):
                names = (
                    [node.module or ""]
                    if isinstance(node, ast.ImportFrom)
                    else [a.name for a in node.names]
                    if isinstance(node, ast.Import)
                    else []
                )
                if any(name.startswith("replicate") for name in names):
                    found.add((str(path.relative_to(ROOT / "src")), function.name))
    assert found == set(DEFERRED_IMPORTS), (
        f"deferred but not listed: {sorted(found - set(DEFERRED_IMPORTS))}; "
        f"listed but not deferred: {sorted(set(DEFERRED_IMPORTS) - found)}"
    )
