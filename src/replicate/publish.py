"""Executed notebooks fit to publish, in ``figures/<profile>/notebooks/``.

The pipeline executes each notebook into ``runs/<profile>/`` (git-ignored) and publishes a
cleaned copy beside the profile's figures (:func:`publish_notebook`); the ``default`` profile's
are committed, so that a reader sees every figure, table and conclusion without running
anything. :func:`clean_notebook` is a pure function on a notebook in nbformat's v4 JSON form. It
keeps the cells and their sources, every rich output (the figures, at the profile's dpi, and the
tables) and papermill's metadata (parameters, timings), and removes what is not the record:

1. Progress lines (:data:`replicate.progress.PREFIX`) in stream outputs: of each bar only its
   final state stays, without the prefix. A bar is known by its description; within a cell, a
   later line of the same bar replaces the earlier one, unless its count went down (a new bar).
   Messages written through a bar (``bar.write``) go.
2. Library banners (:data:`BANNERS`: PyBullet's ``pybullet build time: ...``, printed by every
   process that imports it) and kernel log lines (:data:`KERNEL_LOG`:
   ``[IPKernelApp] WARNING | ...``).
3. Absolute paths of the machine, in every text of the notebook (sources, outputs, metadata;
   never inside binary outputs such as the base64 PNGs): a path under one of the project
   ``roots`` becomes relative to it (the root itself ``.``), so
   ``PosixPath('/somewhere/project/figures/default/a.png')`` reads
   ``PosixPath('figures/default/a.png')``; a path under the ``home`` folder starts with ``~``.
4. Stream outputs of one name in a row become one (as a notebook shows them); an output left
   empty goes.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from replicate.progress import PREFIX
from replicate.storage import atomic_write_bytes

__all__ = [
    "BANNERS",
    "KERNEL_LOG",
    "clean_notebook",
    "publish_notebook",
]

#: Lines that libraries print on import, not results.
BANNERS = (re.compile(r"^pybullet build time: "),)
#: A Jupyter application's log line (the kernel's own warnings, not the notebook's).
KERNEL_LOG = re.compile(r"^\[\w+App\] (?:DEBUG|INFO|WARNING|ERROR|CRITICAL) \| ")
#: A tqdm bar's line (after :data:`PREFIX`): ``desc: 40%|####  | 4/10 [00:01<...]`` or, without
#: a total, ``desc: 4step [00:01, ...]``; ``n`` is its count.
_BAR = re.compile(
    r"^(?:(?P<desc>.*?): )?\s*(?:\d+%\|(?:[^|]*\|)?\s*)?(?P<n>\d+)(?:/\d+|[^\s\[/]*) \[\d"
)


def _is_binary(mime: str) -> bool:
    """Whether a mime bundle's key holds base64 data (a PNG), not text (SVG is text)."""
    return (mime.startswith("image/") and not mime.endswith("+xml")) or mime == "application/pdf"


def _path_rewriter(roots: Sequence[str], home: str | None) -> Callable[[str], str]:
    """A function that rewrites the paths under ``roots`` as relative ones, and ``home`` as
    ``~``, in a text; the longest prefix first, so that a root inside the home folder wins."""
    rules = [(root.rstrip("/"), "") for root in roots]
    if home:
        rules.append((home.rstrip("/"), "~/"))
    rules = sorted((r for r in rules if r[0]), key=lambda r: (-len(r[0]), r[1]))
    # A path inside the prefix ("/x/proj/a" -> "a"), then the prefix alone ("/x/proj" -> "."),
    # never the middle of another path ("/y/x/proj") or the start of another name ("/x/proj-b").
    compiled = []
    for prefix, inside in rules:
        start = r"(?<![\w.~/-])" + re.escape(prefix)
        compiled.append((re.compile(start + "/"), inside))
        compiled.append((re.compile(start + r"(?![\w.~/-])"), inside[:-1] or "."))

    def rewrite(text: str) -> str:
        for pattern, replacement in compiled:
            text = pattern.sub(replacement, text)
        return text

    return rewrite


def _rewrite_paths(value: Any, rewrite: Callable[[str], str]) -> Any:
    """``value`` (a notebook's JSON) with ``rewrite`` applied to every string but binary data."""
    if isinstance(value, str):
        return rewrite(value)
    if isinstance(value, list):
        return [_rewrite_paths(v, rewrite) for v in value]
    if isinstance(value, dict):
        return {k: v if _is_binary(k) else _rewrite_paths(v, rewrite) for k, v in value.items()}
    return value


def _text(value: str | list[str]) -> str:
    return "".join(value) if isinstance(value, list) else value


def _is_noise(line: str) -> bool:
    return bool(KERNEL_LOG.match(line)) or any(banner.match(line) for banner in BANNERS)


def _clean_streams(outputs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A cell's outputs with consecutive streams of a name merged, rules 1 and 2 applied to their
    lines (bars tracked over the whole cell) and empty streams dropped."""
    merged: list[dict[str, Any]] = []
    for output in outputs:
        previous = merged[-1] if merged else None
        if (
            output.get("output_type") == "stream"
            and previous is not None
            and previous.get("output_type") == "stream"
            and previous["name"] == output["name"]
        ):
            previous["text"] = _text(previous["text"]) + _text(output["text"])
        else:
            merged.append(dict(output))
    lines: dict[int, list[str | None]] = {}
    bars: dict[str, tuple[int, int, int]] = {}  # description -> (output, line, count)
    for index, output in enumerate(merged):
        if output.get("output_type") != "stream":
            continue
        kept = lines[index] = []
        for line in _text(output["text"]).splitlines(keepends=True):
            if line.startswith(PREFIX):
                bar = _BAR.match(line[len(PREFIX) :])
                if bar is None:
                    continue  # a message written through a bar
                desc, count = bar["desc"] or "", int(bar["n"])
                if desc in bars and count >= bars[desc][2]:
                    where, position, _ = bars[desc]
                    lines[where][position] = None  # the same bar, further on
                bars[desc] = (index, len(kept), count)
                kept.append(line[len(PREFIX) :])
            elif not _is_noise(line):
                kept.append(line)
    cleaned = []
    for index, output in enumerate(merged):
        if index in lines:
            output["text"] = "".join(line for line in lines[index] if line is not None)
            if not output["text"]:
                continue
        cleaned.append(output)
    return cleaned


def clean_notebook(
    notebook: dict[str, Any], roots: Sequence[str], home: str | None = None
) -> dict[str, Any]:
    """The publishable copy of an executed ``notebook`` (nbformat v4 JSON, as ``nbformat.read``
    returns it; the argument is not changed): the module's rules 1-4, with paths under ``roots``
    made relative and ``home`` written ``~``. Returns an ``nbformat.NotebookNode``."""
    import nbformat

    clean = _rewrite_paths(notebook, _path_rewriter(roots, home))
    for cell in clean.get("cells", []):
        if "outputs" in cell:
            cell["outputs"] = _clean_streams(cell["outputs"])
    return nbformat.from_dict(clean)


def publish_notebook(executed: Path, published: Path, roots: Sequence[Path]) -> Path:
    """Write :func:`clean_notebook` of the executed notebook ``executed`` to ``published``,
    atomically; paths under ``roots`` (each as given and resolved) are made relative, the user's
    home folder is written ``~``. Returns ``published``."""
    import nbformat

    notebook = nbformat.read(executed, as_version=4)
    names = sorted({str(root) for root in roots} | {str(Path(root).resolve()) for root in roots})
    text = nbformat.writes(clean_notebook(notebook, names, home=str(Path.home())))
    return atomic_write_bytes(published, (text if text.endswith("\n") else text + "\n").encode())
