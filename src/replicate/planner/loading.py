"""A ready planner in one line (issue 39): :func:`load_planner`."""

from __future__ import annotations

from pathlib import Path

from replicate.paths import default_network
from replicate.planner.baseline import BaselinePlanner
from replicate.planner.cnn import CnnPlanner, OnnxPlanner
from replicate.planner.common import _Planner
from replicate.planner.oracle import OraclePlanner

__all__ = ["PLANNER_KINDS", "load_planner"]

#: The planners :func:`load_planner` builds, by name.
PLANNER_KINDS = ("cnn", "oracle", "baseline")


def load_planner(kind: str = "cnn", checkpoint: str | Path | None = None, **selection) -> _Planner:
    """A ready planner in one line: ``"cnn"`` (the paper's, :meth:`CnnPlanner.from_checkpoint`:
    ONNX Runtime on the ``best.onnx`` beside the checkpoint), ``"oracle"`` (the exact analytic
    cost on the network's label spec and class table, :meth:`OraclePlanner.from_checkpoint`) or
    ``"baseline"`` (the point-contact planner; no network). ``checkpoint``: a ``best.pt``;
    ``None`` is the committed network behind README's numbers
    (:func:`replicate.paths.default_network`, ``figures/default/network/best.pt``).
    ``selection``: the planner's keywords (``alpha_d`` [classes per metre], ``smoothing``, ...;
    the baseline's ``config``, ``resolution``).

    Every planner answers :meth:`plan` with a :class:`FootholdChoice` (a cell ``(i, j)`` of the
    hip-centred map, its position in metres, the cost) on maps of heights in metres relative to
    the hip (docs/conventions.md).

    The committed network's CNN planner (``kind="cnn"``, ``checkpoint=None``, no ``backend``) is
    an :class:`OnnxPlanner` on the committed ``best.onnx`` alone, without PyTorch (about 0.2 s
    to load instead of 3-4 s): the suite checks that file is the export of the committed
    ``best.pt`` (``tests/test_plan.py``). Any other checkpoint is checked, and exported when
    stale, by :meth:`CnnPlanner.from_checkpoint`."""
    if kind not in PLANNER_KINDS:
        raise ValueError(f"unknown planner kind {kind!r}; choose one of {PLANNER_KINDS}")
    if kind == "baseline":
        return BaselinePlanner(**selection)
    path = Path(checkpoint) if checkpoint is not None else default_network()
    if not path.is_file():
        raise FileNotFoundError(
            f"no network at {path}"
            + (
                ": the committed default network is figures/default/network/best.pt of the "
                "repository (a checkout without it: `make reproduce` trains one under data/)"
                if checkpoint is None
                else ""
            )
        )
    if kind == "oracle":
        return OraclePlanner.from_checkpoint(path, **selection)
    committed = path.with_suffix(".onnx")
    default_backend = selection.get("backend") in (None, "onnxruntime")
    if checkpoint is None and committed.is_file() and default_backend:
        if selection.pop("optimise", True):
            selection.pop("backend", None)
            return OnnxPlanner(committed, **selection)
        selection["optimise"] = False
    return CnnPlanner.from_checkpoint(path, **selection)
