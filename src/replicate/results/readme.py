"""README's generated blocks: which blocks each profile has (its table, :data:`README_BLOCKS`,
and its findings, :data:`replicate.claims.CLAIMS`), refreshing them and checking that they are
current."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

from replicate.claims import CLAIMS, FILE_CLAIMS, claims_markers, render_safely
from replicate.paths import project_root
from replicate.results.grip import (
    GRIP_PROFILE,
    README_GRIP_BEGIN,
    README_GRIP_END,
    render_readme_grip,
)
from replicate.results.study import (
    README_STUDY_BEGIN,
    README_STUDY_END,
    README_STUDY_PROFILE,
    render_readme_study,
)
from replicate.results.summary import (
    README_BEGIN,
    README_END,
    README_PROFILE,
    render_readme_summary,
)
from replicate.storage import atomic_write_bytes, read_json

__all__ = [
    "README",
    "README_BLOCKS",
    "readme_block",
    "readme_blocks",
    "refresh_readme",
    "stale_readme_blocks",
]


README = "README.md"


def readme_block(text: str, markers: tuple[str, str] = (README_BEGIN, README_END)) -> str:
    """The text between the README's markers (the default profile's block, or ``markers``);
    ``ValueError`` if they are missing."""
    begin, end_marker = markers
    try:
        start = text.index(begin) + len(begin)
        end = text.index(end_marker, start)
    except ValueError:
        raise ValueError(f"README lacks the lines {begin!r} ... {end_marker!r}") from None
    return text[start:end].strip("\n") + "\n"


def refresh_readme(results: dict[str, Any], readme: Path, profile: str = README_PROFILE) -> bool:
    """Rewrite the README's generated blocks of ``profile`` (:func:`readme_blocks`: its table
    and its claims) from ``results``; only the blocks change. Returns whether the file changed
    (False, too, when it has no markers or the profile no block: nothing to refresh)."""
    if not readme.is_file():
        return False
    text = readme.read_text()
    changed = False
    for begin, end_marker, render in readme_blocks(profile):
        try:
            old = readme_block(text, (begin, end_marker))
        except ValueError:
            continue
        new = render(results)
        if new == old:
            continue
        start = text.index(begin) + len(begin)
        end = text.index(end_marker, start)
        text = text[:start] + "\n" + new + text[end:]
        changed = True
    if changed:
        atomic_write_bytes(readme, text.encode())
    return changed


def stale_readme_blocks(readme: str, results: dict[str, dict[str, Any]]) -> list[str]:
    """The generated blocks of README text ``readme`` that are not the render of ``results``
    (profile -> its results.json) or whose markers are missing: ``[]`` when all are current."""
    stale = []
    for profile, data in results.items():
        for begin, end_marker, render in readme_blocks(profile):
            try:
                current = readme_block(readme, (begin, end_marker)) == render(data)
            except ValueError:
                current = False
            if not current:
                stale.append(begin)
    return stale


def _claim(render: Callable[[dict[str, Any]], str]) -> Callable[[dict[str, Any]], str]:
    """A claim block's render that says which key it lacks instead of failing."""
    return functools.partial(render_safely, render)


def readme_blocks(profile: str) -> list[tuple[str, str, Callable[[dict[str, Any]], str]]]:
    """Every generated README block of ``profile``: its table (:data:`README_BLOCKS`) and its
    findings (:data:`replicate.claims.CLAIMS`), as (begin marker, end marker, render)."""
    blocks = [README_BLOCKS[profile]] if profile in README_BLOCKS else []
    source = f"figures/{profile}/results.json"
    for name, render in CLAIMS.get(profile, {}).items():
        blocks.append((*claims_markers(name, source), _claim(render)))
    for name, (path, render) in FILE_CLAIMS.get(profile, {}).items():
        blocks.append((*claims_markers(name, path), _file_claim(path, render)))
    return blocks


#: profile -> (begin marker, end marker, render) of each generated README block.
README_BLOCKS: dict[str, tuple[str, str, Callable[[dict[str, Any]], str]]] = {
    README_PROFILE: (README_BEGIN, README_END, render_readme_summary),
    README_STUDY_PROFILE: (README_STUDY_BEGIN, README_STUDY_END, render_readme_study),
    GRIP_PROFILE: (README_GRIP_BEGIN, README_GRIP_END, render_readme_grip),
}


def _file_claim(path: str, render: Callable[[dict[str, Any]], str]) -> Callable[[Any], str]:
    """A claim block rendered from the committed file ``path`` (relative to the repository),
    whatever results it is handed."""

    def block(_results: Any) -> str:
        return render_safely(render, read_json(project_root() / path))

    return block
