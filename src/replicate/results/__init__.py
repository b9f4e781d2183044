"""Results as users read them: ``results.md`` (one row per headline result of the paper, ours
beside the paper's) and README's generated blocks, both rendered from ``results.json``.

- :mod:`replicate.results.provenance`: reading merged results (dotted-path lookup) and their
  provenance (one code hash and one profile per run);
- :mod:`replicate.results.format`: values with their intervals, measures' formats, markdown
  tables;
- :mod:`replicate.results.rows`: the ``results.md`` rows (:data:`ROWS`) and their table;
- :mod:`replicate.results.summary`, :mod:`replicate.results.study`,
  :mod:`replicate.results.grip`: README's blocks of the default profile's numbers (one function
  per table), of the alpha_d study and of the grip study (with notebook 08's rows);
- :mod:`replicate.results.readme`: which blocks each profile has (with the claims'), refreshing
  and checking them.

Every name below is importable from ``replicate.results`` as before the split.
"""

from __future__ import annotations

from pathlib import Path

from replicate.paths import figures_dir, project_root
from replicate.results.format import EPOCH_KEYS, PRIMARY_ALPHA_D, STEP_REPORT, STUDY_TRENDS
from replicate.results.provenance import SHARED_PROVENANCE, lookup, provenance_problems, sections
from replicate.results.readme import (
    README,
    README_BLOCKS,
    readme_block,
    readme_blocks,
    refresh_readme,
    stale_readme_blocks,
)
from replicate.results.rows import RESULTS_MD, ROWS, Row, ours, render_results, report_keys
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
    "EPOCH_KEYS",
    "PRIMARY_ALPHA_D",
    "README",
    "README_BEGIN",
    "README_BLOCKS",
    "README_END",
    "README_PROFILE",
    "README_STUDY_BEGIN",
    "README_STUDY_END",
    "README_STUDY_PROFILE",
    "RESULTS_MD",
    "ROWS",
    "SHARED_PROVENANCE",
    "STEP_REPORT",
    "STUDY_TRENDS",
    "Row",
    "lookup",
    "ours",
    "provenance_problems",
    "readme_block",
    "readme_blocks",
    "refresh_readme",
    "render_readme_study",
    "render_readme_summary",
    "render_results",
    "report_keys",
    "sections",
    "stale_readme_blocks",
    "write_results_md",
]


def write_results_md(profile_name: str, root: Path | None = None) -> Path:
    """Render ``figures/<profile>/results.md`` from its ``results.json``; for the ``default`` and
    ``study`` profiles also refresh the README's generated block (:func:`refresh_readme`)."""
    folder = figures_dir(profile_name, root)
    results = read_json(folder / "results.json")
    path = atomic_write_bytes(folder / RESULTS_MD, render_results(results).encode())
    refresh_readme(results, (root or project_root()) / README, profile_name)
    return path
