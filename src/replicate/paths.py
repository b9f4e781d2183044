"""Where things live: the project root and the per-profile folders (docs/design.md, project shape).

The root is ``$REPLICATE_ROOT`` when set, else the checkout this package was installed from
(``pip install -e .``), else the current directory. Paths never depend on the working directory
when the package is installed from a checkout, so notebooks run from anywhere.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = [
    "REFERENCE_DIR",
    "cache_dir",
    "checkout",
    "data_dir",
    "dataset_dir",
    "default_network",
    "figures_dir",
    "model_dir",
    "network_dir",
    "notebooks_dir",
    "project_root",
    "published_dir",
    "reference_dir",
    "reference_file",
    "runs_dir",
]


def checkout() -> Path | None:
    """The checkout this package was installed from (``pip install -e .``), or None."""
    candidate = Path(__file__).resolve().parents[2]
    if (candidate / "pyproject.toml").is_file() and (candidate / "notebooks").is_dir():
        return candidate
    return None


def project_root() -> Path:
    """The project root (holds ``pyproject.toml``, ``notebooks/``, ``data/``, ``figures/``)."""
    env = os.environ.get("REPLICATE_ROOT")
    if env:
        return Path(env).resolve()
    return checkout() or Path.cwd().resolve()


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


def published_dir(profile: str, root: Path | None = None) -> Path:
    """``figures/<profile>/notebooks/``: the executed notebooks, cleaned to be read
    (:mod:`replicate.publish`; the ``default`` profile's are committed)."""
    return figures_dir(profile, root) / "notebooks"


#: ``reference/``: the authors' released reference files (``reference/README.md``).
REFERENCE_DIR = "reference"


def reference_dir(root: Path | None = None) -> Path:
    """``reference/`` of the project: the authors' released reference files (comparison only,
    never training data; see ``reference/README.md``). ``$REPLICATE_REFERENCE`` overrides it."""
    env = os.environ.get("REPLICATE_REFERENCE")
    if env:
        return Path(env)
    return (root or project_root()) / REFERENCE_DIR


def reference_file(name: str, root: Path | None = None) -> Path:
    """The reference file ``name`` (e.g. ``"released_model_test_confusion_matrix.csv"``) in
    :func:`reference_dir`; ``FileNotFoundError`` naming the file and the folder if it is missing."""
    folder = reference_dir(root)
    path = folder / name
    if not path.is_file():
        raise FileNotFoundError(
            f"reference file {name!r} is missing from {folder} (the authors' released files are "
            "committed under reference/; see reference/README.md)"
        )
    return path


def dataset_dir(profile: str, root: Path | None = None) -> Path:
    """``data/<profile>/dataset/``: the labelled dataset (shards, metadata, class table)."""
    return data_dir(profile, root) / "dataset"


def model_dir(profile: str, root: Path | None = None) -> Path:
    """``data/<profile>/model/``: the trained network (``best.pt``, ``last.pt``, history)."""
    return data_dir(profile, root) / "model"


def network_dir(root: Path | None = None) -> Path:
    """``figures/default/network/``: the committed network behind the ``default`` results
    (``best.pt`` without its training state, ``best.onnx``; issue 39)."""
    return figures_dir("default", root) / "network"


def default_network(root: Path | None = None) -> Path:
    """The committed default network's checkpoint, ``figures/default/network/best.pt``."""
    return network_dir(root) / "best.pt"
