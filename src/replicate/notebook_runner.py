"""One notebook of the pipeline (:mod:`replicate.pipeline`): found (``notebooks/NN_*.ipynb``),
parameterised from a profile (its ``parameters`` cell's names) and executed with papermill in a
kernel that runs over IPC, draws at the profile's dpi (up to :data:`SHOWN_DPI_MAX`) and writes
its own output to a log beside the executed copy; the kernel's progress lines and warnings reach
the runner's output through :class:`KernelStderr`; a failing cell raises
:class:`NotebookFailed` naming it and the executed copy."""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from jupyter_client.manager import AsyncKernelManager
from traitlets import Unicode

from replicate.environ import temporary_environ
from replicate.paths import notebooks_dir, runs_dir
from replicate.profiles import as_dict, get_profile
from replicate.progress import PREFIX

__all__ = [
    "SHOWN_DPI_MAX",
    "KernelStderr",
    "Notebook",
    "NotebookFailed",
    "RunnerKernelManager",
    "discover_notebooks",
    "execute_notebook",
    "kernel_options",
    "notebook_parameters",
    "say",
    "select_notebooks",
]


def say(line: str) -> None:
    """Print a line at once (stdout is block-buffered when it is a pipe, as in a CI log)."""
    print(line, flush=True)


class NotebookFailed(RuntimeError):
    """A notebook raised; the message names it, the failing cell and the executed copy."""

    def __init__(self, notebook: str, cell: str, error: str, executed: Path) -> None:
        self.notebook, self.cell, self.error, self.executed = notebook, cell, error, executed
        super().__init__(
            f"notebook {notebook} failed in {cell}: {error}\n"
            f"  open the executed copy to see the traceback: {executed}"
        )


@dataclass(frozen=True)
class Notebook:
    """A pipeline notebook: ``id`` is its two-digit prefix, ``stem`` its name without suffix."""

    id: str
    path: Path

    @property
    def stem(self) -> str:
        return self.path.stem


def discover_notebooks(root: Path | None = None) -> list[Notebook]:
    """The ``NN_*.ipynb`` notebooks under ``notebooks/``, in numeric order."""
    found = sorted(notebooks_dir(root).glob("[0-9][0-9]_*.ipynb"))
    notebooks = [Notebook(p.name[:2], p) for p in found]
    ids = [nb.id for nb in notebooks]
    duplicated = sorted({i for i in ids if ids.count(i) > 1})
    if duplicated:
        raise ValueError(f"several notebooks share the number(s) {duplicated}")
    return notebooks


def select_notebooks(
    notebooks: Sequence[Notebook], only: Sequence[str] | None = None, start: str | None = None
) -> list[Notebook]:
    """Filter by ``--only`` ids or from the ``--from`` id on; unknown ids raise ``ValueError``."""
    ids = [nb.id for nb in notebooks]
    wanted = [*(only or ()), *([start] if start else [])]
    unknown = [i for i in wanted if i not in ids]
    if unknown:
        raise ValueError(f"unknown notebook id(s) {unknown}; available: {ids}")
    if only:
        return [nb for nb in notebooks if nb.id in set(only)]
    if start:
        return notebooks[ids.index(start) :]
    return list(notebooks)


def notebook_parameters(path: Path, profile_name: str) -> dict[str, Any]:
    """``profile`` plus the profile fields that the notebook's ``parameters`` cell declares."""
    import papermill

    declared = papermill.inspect_notebook(str(path))
    if "profile" not in declared:
        raise ValueError(f"{path.name} has no `profile` in its parameters cell")
    values = as_dict(get_profile(profile_name))
    params: dict[str, Any] = {"profile": profile_name}
    params.update({k: v for k, v in values.items() if k in declared and k != "name"})
    return params


class RunnerKernelManager(AsyncKernelManager):
    """The runner's kernels write their own stdout and stderr to ``output_file``, not to the
    runner's terminal. That is ipykernel's log (e.g. the interrupt it logs when it is shut down)
    and its echo of what the kernel's processes print at the file-descriptor level (PyBullet's
    banner in every worker), which ipykernel also sends to the notebook, where
    :class:`KernelStderr` passes the progress lines and warnings on."""

    output_file = Unicode(help="The file for the kernel process's stdout and stderr").tag(
        config=True
    )

    async def _async_launch_kernel(self, kernel_cmd: list[str], **kw: Any) -> None:
        with open(self.output_file, "wb") as output:  # the kernel holds its own descriptor
            await super()._async_launch_kernel(
                kernel_cmd, **{**kw, "stdout": output, "stderr": output}
            )


#: The finest resolution at which a notebook shows its figures, matplotlib's own: the `default`
#: profile's 150 dpi (its PNGs') would take its published notebooks over 6 MB (about 6.1 MB,
#: estimated from the committed PNGs and the smoke run's notebooks).
SHOWN_DPI_MAX = 100


def kernel_options(profile_name: str, output_file: Path) -> dict[str, Any]:
    """papermill's engine options for a notebook's kernel: a :class:`RunnerKernelManager` that
    writes the kernel's own output to ``output_file``, over IPC (Unix sockets in Jupyter's runtime
    folder, which only this user can open) instead of TCP on loopback, for which ipykernel warns
    "Kernel is running over TCP without encryption" at every start: no port is opened, so nothing
    travels unencrypted. The figures a notebook shows are drawn at the profile's ``figure_dpi``
    (its PNGs'), up to :data:`SHOWN_DPI_MAX`."""
    from traitlets.config import Config

    dpi = min(get_profile(profile_name).figure_dpi, SHOWN_DPI_MAX)
    manager = {"transport": "ipc", "output_file": str(output_file)}
    return {
        "kernel_manager_class": RunnerKernelManager,
        "config": Config({RunnerKernelManager.__name__: manager}),
        "extra_arguments": [
            f"--InlineBackend.print_figure_kwargs={{'bbox_inches': 'tight', 'dpi': {dpi}}}"
        ],
    }


#: A warning or error line a kernel writes to stderr (``UserWarning: ...``, ``RuntimeError: ...``).
_WARNING = re.compile(r"\b[A-Z]\w*(Warning|Error)\b:")


class KernelStderr:
    """papermill's ``stderr_file``: of a kernel's stderr, passes the :mod:`replicate.progress`
    lines (prefix removed) and warning / error lines to ``log``, each after ``label``; drops the
    rest (e.g. pybullet's banner). Text arrives in pieces; a line is passed once it is complete."""

    def __init__(self, log: Callable[[str], None], label: str) -> None:
        self.log, self.label, self._partial = log, label, ""

    def write(self, text: str) -> int:
        *lines, self._partial = re.split(r"[\r\n]", self._partial + text)
        for line in lines:
            self._emit(line)
        return len(text)

    def _emit(self, line: str) -> None:
        if line.startswith(PREFIX):
            self.log(f"{self.label} {line[len(PREFIX) :].strip()}")
        elif _WARNING.search(line):
            self.log(f"{self.label} {line.strip()}")

    def flush(self) -> None:
        pass

    def close(self) -> None:
        """Pass what is left of an unfinished last line."""
        line, self._partial = self._partial, ""
        self._emit(line)


def execute_notebook(
    notebook: Notebook,
    profile_name: str,
    root: Path,
    progress: bool = True,
    log: Callable[[str], None] = say,
) -> Path:
    """Execute one notebook with papermill; returns the executed copy's path. With ``progress``
    the kernel's progress lines and warnings go to ``log`` as they come (:class:`KernelStderr`).
    The kernel is started by :func:`kernel_options`; its own output goes to
    ``runs/<profile>/<notebook>.kernel.log``, which a message names when the kernel dies."""
    import papermill

    out = runs_dir(profile_name, root) / notebook.path.name
    out.parent.mkdir(parents=True, exist_ok=True)
    kernel_output = out.with_suffix(".kernel.log")
    params = notebook_parameters(notebook.path, profile_name)
    stderr = KernelStderr(log, f"[{profile_name}] {notebook.stem} |") if progress else None
    # Plain progress lines in the kernels (a user's own REPLICATE_PROGRESS, e.g. "off", wins).
    mode = os.environ.get("REPLICATE_PROGRESS") or "plain"
    try:
        with temporary_environ(REPLICATE_ROOT=str(root), REPLICATE_PROGRESS=mode):
            papermill.execute_notebook(
                str(notebook.path),
                str(out),
                parameters=params,
                cwd=str(notebook.path.parent),
                kernel_name="python3",
                language="python",
                progress_bar=False,  # its cell counter would garble the progress lines
                stderr_file=stderr,
                **kernel_options(profile_name, kernel_output),
            )
    except papermill.PapermillExecutionError as err:
        cell = f"cell In [{err.exec_count}] (index {err.cell_index} of the executed copy)"
        first_line = err.source.strip().splitlines()[0] if err.source.strip() else ""
        if first_line:
            cell += f", starting `{first_line[:80]}`"
        raise NotebookFailed(notebook.stem, cell, f"{err.ename}: {err.evalue}", out) from None
    except Exception:  # the kernel died or did not start: its own output may say why
        log(f"[{profile_name}] {notebook.stem} stopped; the kernel's own output: {kernel_output}")
        raise
    finally:
        if stderr is not None:
            stderr.close()
    return out
