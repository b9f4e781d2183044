"""Where things live: the project root and the per-profile folders (design.md, project shape).

The root is ``$REPLICATE_ROOT`` when set, else the checkout this package was installed from
(``pip install -e .``), else the current directory. Paths never depend on the working directory
when the package is installed from a checkout, so notebooks run from anywhere.
"""

from __future__ import annotations

import os
from pathlib import Path


def project_root() -> Path:
    """The project root (holds ``pyproject.toml``, ``notebooks/``, ``data/``, ``figures/``)."""
    env = os.environ.get("REPLICATE_ROOT")
    if env:
        return Path(env).resolve()
    checkout = Path(__file__).resolve().parents[2]
    if (checkout / "pyproject.toml").is_file() and (checkout / "notebooks").is_dir():
        return checkout
    return Path.cwd().resolve()


def notebooks_dir(root: Path | None = None) -> Path:
    return (root or project_root()) / "notebooks"


def data_dir(profile: str, root: Path | None = None) -> Path:
    """``data/<profile>/``: generated datasets and models of a profile."""
    return (root or project_root()) / "data" / profile


def cache_dir(root: Path | None = None) -> Path:
    """``data/cache/``: caches keyed by a hash of their inputs, shared by every profile."""
    return (root or project_root()) / "data" / "cache"


def figures_dir(profile: str, root: Path | None = None) -> Path:
    """``figures/<profile>/``: figures (PNG) and each notebook's numbers (JSON)."""
    return (root or project_root()) / "figures" / profile


def runs_dir(profile: str, root: Path | None = None) -> Path:
    """``runs/<profile>/``: the executed copies of the notebooks."""
    return (root or project_root()) / "runs" / profile


def reference_dir(root: Path | None = None) -> Path:
    """The authors' released reference files: ``$REPLICATE_REFERENCE``, else ``../shared/reference``
    beside the project (comparison only, never training data)."""
    env = os.environ.get("REPLICATE_REFERENCE")
    if env:
        return Path(env)
    return (root or project_root()).parent / "shared" / "reference"
