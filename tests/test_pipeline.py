"""The papermill runner on tiny notebooks written by the test, in a temporary project root."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import nbformat
import pytest
from conftest import ROOT

from replicate import pipeline
from replicate.pipeline import (
    NotebookFailed,
    discover_notebooks,
    git_commit,
    main,
    run_pipeline,
    select_notebooks,
)
from replicate.profiles import as_dict, get_profile
from replicate.results import provenance_problems

WRITE_NUMBERS = """
from replicate.paths import figures_dir
from replicate.profiles import get_profile
from replicate.storage import atomic_write_json
cfg = get_profile(profile, seed=seed)
atomic_write_json(figures_dir(cfg.name) / "{stem}.json", {{"seed": cfg.seed, "answer": 42}})
"""


def _notebook(path: Path, *sources: str) -> None:
    nb = nbformat.v4.new_notebook()
    params = nbformat.v4.new_code_cell('profile = "default"\nseed = None')
    params.metadata["tags"] = ["parameters"]
    nb.cells = [params, *(nbformat.v4.new_code_cell(s) for s in sources)]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3"}
    nb.metadata["language_info"] = {"name": "python"}
    path.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, path)


@pytest.fixture
def project(tmp_path: Path) -> Path:
    nbs = tmp_path / "notebooks"
    _notebook(nbs / "01_first.ipynb", WRITE_NUMBERS.format(stem="01_first"))
    _notebook(nbs / "02_broken.ipynb", "x = 1", "raise RuntimeError('boom in cell two')")
    _notebook(nbs / "03_last.ipynb", WRITE_NUMBERS.format(stem="03_last"))
    return tmp_path


def test_selection_by_only_and_from(project):
    notebooks = discover_notebooks(project)
    assert [nb.id for nb in notebooks] == ["01", "02", "03"]
    assert [nb.id for nb in select_notebooks(notebooks, only=["03", "01"])] == ["01", "03"]
    assert [nb.id for nb in select_notebooks(notebooks, start="02")] == ["02", "03"]
    with pytest.raises(ValueError, match="unknown notebook id"):
        select_notebooks(notebooks, only=["07"])


def test_runs_inject_profile_and_merge_results(project):
    results = run_pipeline("smoke", only=["01", "03"], root=project, progress=False)
    merged = json.loads(results.read_text())
    assert merged["profile"] == "smoke"
    numbers = merged.pop("01_first")
    metadata = numbers.pop("metadata")
    assert numbers == {"seed": 0, "answer": 42}
    # Provenance: the temporary project is no git repository, so no commit.
    assert metadata == {
        "commit": None,
        "code_hash": pipeline.code_hash(),
        "profile": as_dict(get_profile("smoke")),
    }
    assert provenance_problems(json.loads(results.read_text())) == []
    assert set(merged["notebook_seconds"]) == {"01_first", "03_last"}
    assert all(s > 0 for s in merged["notebook_seconds"].values())
    executed = nbformat.read(project / "runs" / "smoke" / "01_first.ipynb", as_version=4)
    injected = [c for c in executed.cells if "injected-parameters" in c.metadata.get("tags", [])]
    assert injected and 'profile = "smoke"' in injected[0].source
    assert "seed = 0" in injected[0].source
    # The published copy is the executed one with the project's paths made relative.
    published = project / "figures" / "smoke" / "notebooks" / "01_first.ipynb"
    assert str(project) in (project / "runs" / "smoke" / "01_first.ipynb").read_text()
    assert str(project) not in published.read_text()
    clean = nbformat.read(published, as_version=4)
    assert clean.metadata.papermill.input_path == "notebooks/01_first.ipynb"
    assert [c.source for c in clean.cells] == [c.source for c in executed.cells]


def test_a_failing_notebook_stops_the_run_and_keeps_earlier_outputs(project, capsys):
    with pytest.raises(NotebookFailed) as info:
        run_pipeline("smoke", root=project, progress=False)
    message = str(info.value)
    assert "02_broken" in message and "RuntimeError: boom in cell two" in message
    # Executed copy: injected parameters, parameters, x = 1, then the raising cell.
    assert "In [4]" in message and "index 3" in message and "raise RuntimeError" in message
    executed = project / "runs" / "smoke" / "02_broken.ipynb"
    assert str(executed) in message and executed.exists()
    assert (project / "figures" / "smoke" / "01_first.json").exists()
    assert not (project / "figures" / "smoke" / "03_last.json").exists()  # never ran
    merged = json.loads((project / "figures" / "smoke" / "results.json").read_text())
    assert "01_first" in merged and "02_broken" not in merged["notebook_seconds"]


def test_a_dead_kernel_stops_the_run_and_names_its_output(project):
    _notebook(project / "notebooks" / "04_dies.ipynb", "import os\nos._exit(3)")
    logs: list[str] = []
    with pytest.raises(RuntimeError):  # nbclient's DeadKernelError
        run_pipeline("smoke", only=["04"], root=project, progress=False, log=logs.append)
    output = project / "runs" / "smoke" / "04_dies.kernel.log"
    assert logs[-1] == f"[smoke] 04_dies stopped; the kernel's own output: {output}"
    assert output.is_file()


def test_cli_reports_failures_with_exit_status(project, monkeypatch, capsys):
    monkeypatch.setenv("REPLICATE_ROOT", str(project))
    assert main(["--profile", "smoke", "--only", "02", "--no-progress"]) == 1
    assert "02_broken" in capsys.readouterr().err
    assert main(["--profile", "smoke", "--from", "09"]) == 1
    with pytest.raises(SystemExit):
        main(["--profile", "gigantic"])


def test_rerun_skips_complete_notebooks_and_never_reuses_changed_ones(project):
    logs: list[str] = []
    run_pipeline("smoke", only=["01", "03"], root=project, progress=False, log=logs.append)
    first = (project / "figures" / "smoke" / "01_first.json").stat().st_mtime_ns
    logs.clear()
    run_pipeline("smoke", only=["01", "03"], root=project, progress=False, log=logs.append)
    assert sum("up to date" in line for line in logs) == 2
    assert (project / "figures" / "smoke" / "01_first.json").stat().st_mtime_ns == first
    # Another profile has its own keys: nothing of smoke's is reused for it.
    logs.clear()
    run_pipeline("paper", only=["01"], root=project, progress=False, log=logs.append)
    assert not any("up to date" in line for line in logs)
    # A changed notebook reruns, and so does everything after it.
    _notebook(
        project / "notebooks" / "01_first.ipynb", "y = 2", WRITE_NUMBERS.format(stem="01_first")
    )
    logs.clear()
    run_pipeline("smoke", only=["01", "03"], root=project, progress=False, log=logs.append)
    assert not any("up to date" in line for line in logs)
    # --force reruns what is up to date.
    logs.clear()
    run_pipeline("smoke", only=["03"], root=project, progress=False, log=logs.append, force=True)
    assert not any("up to date" in line for line in logs)
    keys = json.loads((project / "data" / "smoke" / "pipeline_keys.json").read_text())
    assert set(keys) == {"01_first", "03_last"}


def test_a_change_to_the_package_reruns_the_notebooks(project, tmp_path, monkeypatch):
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    (package / "sub" / "b.py").write_text("y = 2\n")
    before = pipeline.package_digest(package)
    assert pipeline.package_digest(package) == before
    (package / "sub" / "b.py").write_text("y = 3\n")
    assert pipeline.package_digest(package) != before
    # The real package is in every notebook's key.
    logs: list[str] = []
    run_pipeline("smoke", only=["01", "03"], root=project, progress=False, log=logs.append)
    assert not any("mixes runs" in line for line in logs)
    monkeypatch.setattr(pipeline, "PACKAGE_DIR", package)
    logs.clear()
    run_pipeline("smoke", only=["01"], root=project, progress=False, log=logs.append)
    assert not any("up to date" in line for line in logs)
    # Its section records the new code; the report warns that 03's is of the old.
    merged = json.loads((project / "figures" / "smoke" / "results.json").read_text())
    assert merged["01_first"]["metadata"]["code_hash"] == pipeline.package_digest(package)
    text = "\n".join(logs)
    assert "results.json mixes runs" in text and "metadata.code_hash differs: 01_first: " in text


def _git(root: Path, *args: str) -> str:
    identity = ["-c", "user.name=test", "-c", "user.email=test@example.org"]
    command = ["git", "-C", str(root), *identity, *args]
    return subprocess.run(command, capture_output=True, text=True, check=True).stdout.strip()


@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_git_commit_names_the_commit_and_a_tree_changed_outside_the_outputs(tmp_path):
    assert git_commit(tmp_path) is None  # not a git repository
    for name in ("src/code.py", "figures/default/results.json", "README.md"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("1\n")
    _git(tmp_path, "init", "-q")
    assert git_commit(tmp_path) is None  # no commit yet
    _git(tmp_path, "add", ".")
    _git(tmp_path, "commit", "-q", "-m", "first")
    head = _git(tmp_path, "rev-parse", "HEAD")
    assert git_commit(tmp_path) == head
    # What the pipeline writes itself does not make the tree dirty...
    (tmp_path / "figures" / "default" / "results.json").write_text("2\n")
    (tmp_path / "figures" / "smoke").mkdir()
    (tmp_path / "figures" / "smoke" / "results.json").write_text("2\n")
    (tmp_path / "README.md").write_text("2\n")
    assert git_commit(tmp_path) == head
    # ...a changed or a new file anywhere else does.
    (tmp_path / "src" / "code.py").write_text("2\n")
    assert git_commit(tmp_path) == head + "+dirty"
    _git(tmp_path, "checkout", "-q", "--", "src")
    (tmp_path / "src" / "new.py").write_text("")
    assert git_commit(tmp_path) == head + "+dirty"


def _section(commit: str = "c1", code: str = "a" * 64, **profile: object) -> dict:
    fields = {"name": "default", "seed": 0, "platform_seeds": 10, **profile}
    return {"metadata": {"commit": commit, "code_hash": code, "profile": fields}, "x": 1}


def test_provenance_problems_name_sections_of_other_code_or_profiles():
    one_run = {
        "profile": "default",
        "notebook_seconds": {"01_a": 1.0, "02_b": 2.0},
        "01_a": _section(),
        "02_b": _section(commit="c2"),  # a later commit that changed no code: the same run
    }
    assert provenance_problems(one_run) == []
    other_code = {**one_run, "03_c": _section(code="b" * 64)}
    assert provenance_problems(other_code) == [
        f"metadata.code_hash differs: 01_a, 02_b: {'a' * 12}; 03_c: {'b' * 12}"
    ]
    other_profile = {**one_run, "02_b": _section(platform_seeds=5)}
    assert provenance_problems(other_profile) == [
        "metadata.profile differs: 01_a: platform_seeds=10; 02_b: platform_seeds=5"
    ]
    unrecorded = {**one_run, "03_c": {"metadata": {"seed": 0}}}
    assert provenance_problems(unrecorded) == [
        "03_c: no metadata.code_hash",
        "03_c: no metadata.profile",
    ]


def test_committed_results_come_from_one_run():
    """Every section of the committed ``figures/default/results.json`` has one code hash and one
    profile: the numbers of one ``make reproduce``."""
    results = json.loads((ROOT / "figures" / "default" / "results.json").read_text())
    problems = provenance_problems(results)
    assert not problems, "\n".join(problems)
