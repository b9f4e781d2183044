"""Run the notebooks in order with papermill, at one profile.

    python -m replicate.pipeline --profile {smoke,default,paper} [--only 01 02 ...] [--from 03]

The notebooks are ``notebooks/NN_*.ipynb``, run in their numeric order. Each gets ``profile``
and every :class:`~replicate.profiles.Profile` field its ``parameters`` cell names, injected by
papermill; the executed copy goes to ``runs/<profile>/``, a copy cleaned to be read
(:mod:`replicate.publish`) to ``figures/<profile>/notebooks/``, its figures and its numbers
(``<notebook>.json``) to ``figures/<profile>/``. After each notebook the numbers are merged into
``figures/<profile>/results.json``, with each notebook's wall time under ``notebook_seconds``.

While a notebook runs, its long steps' progress reaches this runner's output: the kernels get
``REPLICATE_PROGRESS=plain`` (:mod:`replicate.progress`: one ``[progress]`` line per refresh, at
most and at least every ``REPLICATE_PROGRESS_INTERVAL`` seconds, no carriage returns), and
papermill's ``stderr_file`` hands the kernel's stderr to :class:`KernelStderr`, which prints the
progress lines and warnings, each labelled with the notebook; everything else a notebook prints
(tables, DataFrames) stays in its executed copy. The kernels run over IPC, not TCP (no port, and
no ipykernel warning about unencrypted TCP), write their own output (ipykernel's log, the echo of
their processes' banners) to a log beside the executed copy instead of the terminal, and draw
their figures at the profile's dpi, up to 100. At the end the runner prints the results table
(ours beside the paper's), the wall time per notebook and where the outputs are.

A failing notebook stops the run with a message that names the notebook, the failing cell and
the executed copy to open; the outputs of the notebooks before it are kept.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from replicate.cli import plain_text
from replicate.notebook_runner import (
    SHOWN_DPI_MAX,
    KernelStderr,
    Notebook,
    NotebookFailed,
    RunnerKernelManager,
    discover_notebooks,
    execute_notebook,
    kernel_options,
    notebook_parameters,
    say,
    select_notebooks,
)
from replicate.paths import (
    checkout,
    data_dir,
    figures_dir,
    notebooks_dir,
    project_root,
    published_dir,
    runs_dir,
)
from replicate.profiles import PROFILES, as_dict, get_profile
from replicate.publish import publish_notebook
from replicate.results import RESULTS_MD, ROWS, ours, provenance_problems, write_results_md
from replicate.storage import atomic_write_json, read_json

__all__ = [
    "KEYS_FILE",
    "PACKAGE_DIR",
    "PIPELINE_OUTPUTS",
    "RESULTS_FILE",
    "SHOWN_DPI_MAX",
    "KernelStderr",
    "Notebook",
    "NotebookFailed",
    "RunnerKernelManager",
    "code_hash",
    "discover_notebooks",
    "execute_notebook",
    "git_commit",
    "kernel_options",
    "main",
    "merge_results",
    "notebook_key",
    "notebook_parameters",
    "package_digest",
    "project_paths",
    "record_provenance",
    "run_pipeline",
    "say",
    "select_notebooks",
    "summary_lines",
]

RESULTS_FILE = "results.json"
KEYS_FILE = "pipeline_keys.json"  # per profile, in data/<profile>/
PACKAGE_DIR = Path(__file__).resolve().parent  # the replicate package, part of every key


def merge_results(profile_name: str, root: Path, seconds: dict[str, float]) -> Path:
    """Merge ``figures/<profile>/<notebook>.json`` into ``results.json`` (keeps other entries)."""
    folder = figures_dir(profile_name, root)
    path = folder / RESULTS_FILE
    merged: dict[str, Any] = {}
    if path.exists():
        try:
            merged = read_json(path)
        except ValueError:
            merged = {}  # a corrupt merge is rebuilt from the per-notebook files below
    merged["profile"] = profile_name
    merged.setdefault("notebook_seconds", {}).update(seconds)
    for per_notebook in sorted(folder.glob("[0-9][0-9]_*.json")):
        merged[per_notebook.stem] = read_json(per_notebook)
    return atomic_write_json(path, merged)


def package_digest(package: Path) -> str:
    """SHA-256 over every ``.py`` file of ``package`` (relative names and bytes, sorted)."""
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def code_hash() -> str:
    """The ``replicate`` package's code hash, :func:`package_digest` of :data:`PACKAGE_DIR`: part
    of every notebook's key, and recorded in every results section (``metadata.code_hash``)."""
    return package_digest(PACKAGE_DIR)


def notebook_key(notebook: Notebook, profile_name: str, code: str) -> str:
    """What a notebook's outputs depend on: the notebook itself, every profile parameter and the
    ``replicate`` package's code, ``code`` (:func:`code_hash`: a change to a kernel reruns the
    notebooks)."""
    payload = (
        notebook.path.read_bytes()
        + json.dumps(as_dict(get_profile(profile_name)), sort_keys=True).encode()
        + code.encode()
    )
    return hashlib.sha256(payload).hexdigest()[:16]


#: What the pipeline writes into a checkout itself (the figures and numbers of every profile, the
#: README's generated block): no change there makes :func:`git_commit` call the tree dirty.
PIPELINE_OUTPUTS = ("figures", "README.md")


def git_commit(root: Path) -> str | None:
    """The commit checked out at ``root``, with ``"+dirty"`` when the working tree differs from
    it (a changed or an untracked file) outside :data:`PIPELINE_OUTPUTS`; None when ``root`` is
    not in a git repository (or git is not installed)."""

    def git(*args: str) -> str:
        command = ["git", "--no-optional-locks", "-C", str(root), *args]
        return subprocess.run(command, capture_output=True, text=True, check=True).stdout

    try:
        commit = git("rev-parse", "--verify", "HEAD").strip()
        outputs = [f":(exclude){path}" for path in PIPELINE_OUTPUTS]
        changes = git("status", "--porcelain", "--", ".", *outputs)
    except (OSError, subprocess.CalledProcessError):
        return None
    return commit + ("+dirty" if changes.strip() else "")


def record_provenance(
    numbers: Path, commit: str | None, code: str, profile: dict[str, Any]
) -> Path:
    """Write ``metadata.commit``, ``metadata.code_hash`` (``code``) and ``metadata.profile`` (the
    profile's fields) into a notebook's numbers file, atomically; a profile the notebook recorded
    itself (:func:`replicate.storage.run_metadata`) is kept."""
    payload = read_json(numbers)
    metadata = payload.setdefault("metadata", {})
    metadata.update(commit=commit, code_hash=code)
    metadata.setdefault("profile", profile)
    return atomic_write_json(numbers, payload)


def project_paths(root: Path) -> tuple[Path, ...]:
    """The folders whose paths a published notebook shows relative (:mod:`replicate.publish`):
    the project ``root``, and the checkout the package runs from when that is another (a
    temporary copy of the project, as in the tests: its ``.venv`` and ``src/``)."""
    source = checkout()
    return (root,) if source is None or source == root else (root, source)


def _keys_path(profile_name: str, root: Path) -> Path:
    # Beside the data (git-ignored): a fresh clone has none, so it runs everything.
    return data_dir(profile_name, root) / KEYS_FILE


def _read_keys(path: Path) -> dict[str, str]:
    try:
        return read_json(path) if path.is_file() else {}
    except ValueError:
        return {}


def run_pipeline(
    profile_name: str,
    only: Sequence[str] | None = None,
    start: str | None = None,
    root: Path | None = None,
    progress: bool = True,
    log: Callable[[str], None] = say,
    force: bool = False,
) -> Path:
    """Run the selected notebooks in order at ``profile_name``; returns ``results.json``'s path.

    Resume: a notebook is skipped when it completed before with the same key (the notebook's
    bytes and all the profile's parameters, :func:`notebook_key`), its JSON is there, and no
    notebook before it ran in this call; ``force`` runs everything. Raises
    :class:`NotebookFailed` at the first failing notebook (earlier outputs are kept).

    Provenance: the numbers of every notebook that runs record the commit the run started at
    (:func:`git_commit`), the code hash of its key (:func:`code_hash`) and the profile
    (:func:`record_provenance`); a skipped notebook keeps those of the run that wrote them.
    """
    get_profile(profile_name)  # validate before anything runs
    root = (root or project_root()).resolve()
    notebooks = select_notebooks(discover_notebooks(root), only, start)
    if not notebooks:
        raise ValueError(f"no notebooks to run under {notebooks_dir(root)}")
    results = figures_dir(profile_name, root) / RESULTS_FILE
    keys_path = _keys_path(profile_name, root)
    keys = _read_keys(keys_path)
    ran = False
    started = time.perf_counter()
    commit = git_commit(root)  # the tree as the run found it
    seconds_now: dict[str, float] = {}
    for nb in notebooks:
        code = code_hash()
        key = notebook_key(nb, profile_name, code)
        output = figures_dir(profile_name, root) / f"{nb.stem}.json"
        if not force and not ran and keys.get(nb.stem) == key and output.is_file():
            log(f"[{profile_name}] {nb.stem} is up to date (same notebook and parameters): skipped")
            continue
        log(f"[{profile_name}] running {nb.path.name}")
        keys.pop(nb.stem, None)
        atomic_write_json(keys_path, keys)
        t0 = time.perf_counter()
        executed = execute_notebook(nb, profile_name, root, progress=progress, log=log)
        seconds = time.perf_counter() - t0
        seconds_now[nb.stem] = seconds
        ran = True
        published = publish_notebook(
            executed, published_dir(profile_name, root) / nb.path.name, project_paths(root)
        )
        if output.is_file():
            record_provenance(output, commit, code, as_dict(get_profile(profile_name)))
        keys[nb.stem] = key
        atomic_write_json(keys_path, keys)
        results = merge_results(profile_name, root, {nb.stem: round(seconds, 2)})
        write_results_md(profile_name, root)
        log(f"[{profile_name}] {nb.stem} done in {seconds:.1f} s -> {executed}, {published}")
    summary = summary_lines(
        profile_name, root, notebooks, seconds_now, time.perf_counter() - started
    )
    log("\n" + "\n".join(summary))
    return results


def summary_lines(
    profile_name: str,
    root: Path,
    notebooks: Sequence[Notebook],
    seconds_now: dict[str, float],
    wall: float,
) -> list[str]:
    """The end-of-run report: results.md's rows (ours beside the paper's; "not run" where a
    notebook has not run), a warning when ``results.json`` mixes runs of other code or another
    profile (:func:`~replicate.results.provenance_problems`), the wall time of each selected
    notebook (from ``results.json``'s ``notebook_seconds`` for those that were up to date) and
    the paths of the outputs."""
    folder = figures_dir(profile_name, root)
    path = folder / RESULTS_FILE
    try:
        merged = read_json(path) if path.is_file() else {}
    except ValueError:
        merged = {}
    lines = [f"Results, {profile_name} profile (ours beside the paper's):", ""]
    lines += ["| result | ours | paper |", "| --- | --- | --- |"]
    for row in ROWS:
        lines.append(f"| {row.what} | {ours(row, merged)} | {row.paper} |")
    problems = provenance_problems(merged)
    if problems:
        lines += ["", f"Warning: {path.name} mixes runs (rerun these notebooks, or all: --force):"]
        lines += [f"  {problem}" for problem in problems]
    recorded = merged.get("notebook_seconds", {})
    width = max(len(nb.stem) for nb in notebooks)
    lines += ["", "Wall time per notebook:"]
    for nb in notebooks:
        if nb.stem in seconds_now:
            lines.append(f"  {nb.stem:<{width}} {seconds_now[nb.stem]:8.1f} s")
        elif nb.stem in recorded:
            lines.append(f"  {nb.stem:<{width}} {recorded[nb.stem]:8.1f} s (skipped; its last run)")
        else:
            lines.append(f"  {nb.stem:<{width}}        - (not run)")
    lines.append(f"  {'total, this run':<{width}} {wall:8.1f} s")
    lines += [
        "",
        f"Executed notebooks: {runs_dir(profile_name, root)}",
        f"Published, cleaned: {published_dir(profile_name, root)}",
        f"Figures:            {folder}",
        f"Results:            {path}",
        f"Results table:      {folder / RESULTS_MD}",
    ]
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m replicate.pipeline", description=plain_text(__doc__.split("\n\n")[0])
    )
    parser.add_argument("--profile", choices=sorted(PROFILES), default="default")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--only", nargs="+", metavar="NN", help="run only these notebooks")
    group.add_argument("--from", dest="start", metavar="NN", help="run from this notebook on")
    parser.add_argument(
        "--no-progress", action="store_true", help="hide the notebooks' progress lines"
    )
    parser.add_argument(
        "--force", action="store_true", help="rerun notebooks that are up to date as well"
    )
    args = parser.parse_args(argv)
    try:
        run_pipeline(
            args.profile, args.only, args.start, progress=not args.no_progress, force=args.force
        )
    except (NotebookFailed, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
