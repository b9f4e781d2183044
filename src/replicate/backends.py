"""How the CNN planner's network runs and what a checkpoint says about it, below both
:mod:`replicate.planner` and :mod:`replicate.export` (each imports this module, neither the
other's: issue 40). No PyTorch at import: a planner on ``best.onnx`` needs none of it.

- The backends (:data:`BACKENDS`, ``CnnPlanner.from_checkpoint(path, backend=...)``; issue 29,
  environment.md "Planning latency") and the gap in probability within which one stands in for
  the eager network (:data:`OUTPUT_TOLERANCE`).
- The exported file's format (:data:`ONNX_FORMAT`, :data:`METADATA_KEYS`), read without the
  ``onnx`` package (:func:`read_metadata`), and the ONNX Runtime session that runs it
  (:func:`onnx_session`).
- The rules turning class probabilities into a cost map (:data:`COST_RULES`), the heights a
  network may be asked about (:func:`reachable_height_range`, :func:`check_height_range`), and
  what a checkpoint records of both (:func:`checkpoint_settings`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from replicate.kinematics import leg_kinematics
from replicate.monotone import MonotoneMap
from replicate.rebalance import ClassTable

__all__ = [
    "BACKENDS",
    "COST_RULES",
    "METADATA_KEYS",
    "ONNX_FORMAT",
    "OUTPUT_TOLERANCE",
    "check_backend",
    "check_cost_rule",
    "check_height_range",
    "checkpoint_settings",
    "onnx_session",
    "reachable_height_range",
    "read_metadata",
]

#: The CNN planner's backends, the default first (:meth:`CnnPlanner.from_checkpoint`).
BACKENDS = ("onnxruntime", "torchscript", "eager")
#: A backend stands in for the eager network when its probabilities stay this close to eager's.
OUTPUT_TOLERANCE = 1e-5
#: The exported file's format tag (``metadata["format"]``).
ONNX_FORMAT = "replicate.FootholdNet.onnx/1"
#: The metadata keys every export carries.
METADATA_KEYS = (
    "format",
    "class_table",
    "height_range",
    "normalisation",
    "patch_cells",
    "resolution",
    "alpha_d",
    "smoothing",
    "cost_rule",
    "calibration",
    "model_sha256",
    "inputs",
    "outputs",
)
#: The rules turning class probabilities into a cost map
#: (:func:`replicate.planner.expected_classes`), the default first (docs/deviations.md, "CNN
#: cost map"); ``"calibrated"`` needs the checkpoint's calibration (:mod:`replicate.calibration`,
#: issue 38).
COST_RULES = ("feasible_expectation", "expected_level", "calibrated")


def check_backend(backend: str | None, optimise: bool = True) -> str:
    """The backend asked for: one of :data:`BACKENDS`; ``None`` is the default (the first), or
    ``"eager"`` when ``optimise`` is False (the older spelling of it)."""
    if backend is None:
        return BACKENDS[0] if optimise else "eager"
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; backends are {BACKENDS}")
    if not optimise and backend != "eager":
        raise ValueError(f"optimise=False asks for the eager network, not backend {backend!r}")
    return backend


def check_cost_rule(rule: str) -> str:
    if rule not in COST_RULES:
        raise ValueError(f"unknown cost_rule {rule!r}; rules are {COST_RULES}")
    return rule


def reachable_height_range() -> tuple[float, float]:
    """The hip-relative heights [m] a foothold can physically have, from the leg's kinematics:
    ``(-(max_reach + contact_offset), 0.0)``, about ``(-0.726, 0.0)`` for ANYmal C.

    Below: no FOOT position lies farther than :attr:`~replicate.kinematics.LegKinematics.max_reach`
    (0.719 m) from the hip, and the sole touches the ground ``contact_offset`` (7.5 mm) below the
    FOOT frame. Above: nothing above the hip, which no training patch reaches (hips 0.42-0.60 m
    above the patch's ground) and which needs a knee folded up beside the hip. The conservative
    range :meth:`CnnPlanner.from_checkpoint` uses when a checkpoint records no ``height_range``.
    """
    kin = leg_kinematics("LF")
    return (-(kin.max_reach + kin.contact_offset), 0.0)


def check_height_range(height_range) -> tuple[float, float] | None:
    """``None`` or a ``(min, max)`` pair of finite heights [m] with min < max, as floats."""
    if height_range is None:
        return None
    try:
        lo, hi = (float(v) for v in height_range)
    except (TypeError, ValueError):
        raise ValueError(
            f"height_range must be a (min, max) pair of heights in metres, got {height_range!r}"
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"height_range must be finite with min < max, got {height_range!r}")
    return lo, hi


def checkpoint_settings(ckpt: dict[str, Any], path: str | Path) -> dict[str, Any]:
    """What a loaded checkpoint (:func:`replicate.checkpoint.load_checkpoint` of ``path``) says
    its planner is: ``table`` (its :class:`~replicate.rebalance.ClassTable`), ``height_range``
    (the training inputs' ``[min, max]`` it records, else :func:`reachable_height_range`) and
    ``calibration`` (its :class:`~replicate.monotone.MonotoneMap`, or ``None``)."""
    recorded = ckpt.get("height_range")
    try:
        height_range = (
            reachable_height_range() if recorded is None else check_height_range(recorded)
        )
    except ValueError as err:
        raise ValueError(f"{path}: the checkpoint's height_range is unusable: {err}") from None
    calibration = ckpt.get("calibration")
    return {
        "table": ClassTable.from_dict(ckpt["class_table"]),
        "height_range": height_range,
        "calibration": None if calibration is None else MonotoneMap.from_dict(calibration),
    }


def _read_varint(data: bytes, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            return value, pos


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata of an exported file, each of :data:`METADATA_KEYS` decoded from JSON (no
    ``onnx`` needed: a scan of the ModelProto's top-level fields)."""
    data = Path(path).read_bytes()
    pos, props = 0, {}
    while pos < len(data):
        tag, pos = _read_varint(data, pos)
        field, wire = tag >> 3, tag & 7
        if wire == 0:
            _, pos = _read_varint(data, pos)
        elif wire == 2:
            length, pos = _read_varint(data, pos)
            if field == 14:
                entry, epos, kv = data[pos : pos + length], 0, {}
                while epos < len(entry):
                    etag, epos = _read_varint(entry, epos)
                    n, epos = _read_varint(entry, epos)
                    kv[etag >> 3] = entry[epos : epos + n].decode()
                    epos += n
                props[kv.get(1, "")] = kv.get(2, "")
            pos += length
        elif wire == 1:
            pos += 8
        elif wire == 5:
            pos += 4
        else:
            raise ValueError(f"{path}: not an ONNX model (protobuf wire type {wire})")
    if props.get("format") != json.dumps(ONNX_FORMAT):
        raise ValueError(f"{path}: not a {ONNX_FORMAT} export (metadata {sorted(props)})")
    # Our keys are JSON; other tools' (e.g. a quantiser's) are kept as they are.
    return {key: json.loads(v) if key in METADATA_KEYS else v for key, v in props.items()}


def onnx_session(path: str | Path, threads: int | None) -> Any:
    """An ONNX Runtime CPU session on ``path``, ``threads`` intra-op threads (``None``: ONNX
    Runtime's own, one per core), one inter-op thread, every graph optimisation. ONNX Runtime
    is imported here, when a graph is opened."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 0 if threads is None else threads
    options.inter_op_num_threads = 1
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
