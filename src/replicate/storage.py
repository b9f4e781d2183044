"""Atomic writes and run metadata (every file written records its seed and package versions).

A write goes to a temporary file in the target's folder, is flushed to disk, then renamed over
the target: a reader never sees a half-written file, and an interrupted write leaves the old
file in place.
"""

from __future__ import annotations

import json
import math
import os
import platform
import tempfile
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

from replicate.profiles import as_dict

__all__ = [
    "RECORDED_PACKAGES",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_json",
    "package_versions",
    "read_json",
    "run_metadata",
    "to_jsonable",
]

#: Distributions whose versions every metadata block records.
RECORDED_PACKAGES = (
    "replicate",
    "numpy",
    "scipy",
    "torch",
    "matplotlib",
    "pandas",
    "pin",
    "pybullet",
    "example-robot-data",
    "papermill",
)


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` to fill a temporary file, then rename it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp's 0600 would make results unreadable to others
    try:
        write(tmp_path)
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def to_jsonable(value: Any) -> Any:
    """Plain-JSON form of numbers, arrays, tuples and dataclass dicts; non-finite floats -> None."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return to_jsonable(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def atomic_write_json(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` as sorted, indented JSON atomically (same payload, same bytes)."""
    text = json.dumps(to_jsonable(payload), indent=2, sort_keys=True, allow_nan=False) + "\n"
    return atomic_write_bytes(path, text.encode())


def read_json(path: str | Path) -> dict[str, Any]:
    """Read a JSON object, with an error naming the file if it is missing or corrupt."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not valid JSON ({err}); delete it and rerun") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} holds a JSON {type(data).__name__}, expected an object")
    return data


def package_versions() -> dict[str, str]:
    """Installed versions of :data:`RECORDED_PACKAGES` (``"missing"`` when not installed)."""
    versions = {"python": platform.python_version()}
    for name in RECORDED_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "missing"
    return versions


def run_metadata(profile: Any, **extra: Any) -> dict[str, Any]:
    """The metadata block of a written file: profile (all fields), seed, package versions."""

    fields = as_dict(profile)
    return {"profile": fields, "seed": fields["seed"], "versions": package_versions(), **extra}
