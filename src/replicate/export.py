"""The trained network exported for a robot: ``best.onnx`` beside ``best.pt`` (issues #17, #29),
and the CNN planner's backends.

:func:`export_onnx` writes the network of a checkpoint as an ONNX graph (the format ONNX Runtime,
the runtime robots deploy with, reads): inputs ``elevation (B, 1, 40, 40)`` float32, heights
relative to the hip [m] with no NaN (missing cells filled, see below), and ``foot (B, 2)`` float32
``(C_p, C_r)`` [1/m]; output ``probabilities (B, C, 40, 40)``, the softmax of the class logits.
The height normalisation ``(h - height_offset) / height_scale`` is inside the graph. Everything
else a planner needs is in the file's metadata (:data:`METADATA_KEYS`, JSON strings): the class
table (each class's representative level on the 0-255 label scale, the infeasible class last),
the heights the network was trained on, the input normalisation, the selection parameters of
eq. 1 and the rule turning probabilities into a cost map (``cost_rule``, one of
:data:`replicate.planner.COST_RULES`: by default the expected class index over the feasible
classes, renormalised, ``inf`` where the infeasible class is the most likely; files written
before the key plan with the default), the monotone map of the ``"calibrated"`` rule
(``calibration``: knots ``x``, ``y``, or null; :mod:`replicate.monotone`), and the digest of
the weights it was exported from (``model_sha256``, :func:`replicate.checkpoint.state_digest`),
which tells a stale file.

Planning from it needs neither the training code nor PyTorch::

    from replicate.planner import OnnxPlanner
    planner = OnnxPlanner("figures/default/network/best.onnx")
    choice = planner.plan(elevation, nominal, foot, leg="LF")   # as CnnPlanner.plan

which does what :class:`replicate.planner.CnnPlanner` does with ``best.pt`` (the same inputs'
filling, the expected cost from the class table by the file's ``cost_rule``, the 5 x 5
smoothing, the distance term and the argmin): its cost maps equal the eager network's within
1e-5 (a test). Missing cells (NaN) and cells outside ``height_range`` are infeasible; before the
network, heights are clipped to ``height_range`` and missing cells are filled with the map's
median of the valid ones.

The CNN planner's backends (:data:`replicate.backends.BACKENDS`,
``CnnPlanner.from_checkpoint(path, backend=...)``): ONNX Runtime by default
(:func:`replicate.planner.onnx_planner`, which exports through this module: the fastest path
whose probabilities stay within :data:`OUTPUT_TOLERANCE` of the eager network's; environment.md,
"Planning latency"), the frozen TorchScript graph as its fallback and the speed reference, the
eager network as the reference for the outputs.

The metadata is written without the ``onnx`` package (appended protobuf fields of the ModelProto,
:func:`_metadata_bytes`) and read back without it (:func:`replicate.backends.read_metadata`); the
export itself needs ``onnx`` (PyTorch's exporter), running the graph ``onnxruntime``, both regular
dependencies.
"""

from __future__ import annotations

import importlib.util
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from replicate.backends import (
    BACKENDS,
    COST_RULES,
    METADATA_KEYS,
    ONNX_FORMAT,
    OUTPUT_TOLERANCE,
    check_backend,
    checkpoint_settings,
    read_metadata,
)
from replicate.checkpoint import load_checkpoint, model_from_checkpoint, state_digest
from replicate.cost import ALPHA_D, SMOOTHING
from replicate.storage import atomic_write
from replicate.terrain import example_patch

__all__ = [
    "BACKENDS",
    "METADATA_KEYS",
    "ONNX_FORMAT",
    "ONNX_OPSET",
    "OUTPUT_TOLERANCE",
    "check_backend",
    "export_onnx",
    "is_current",
    "onnx_available",
    "probability_gap",
    "read_metadata",
]

#: The opset the graph is exported with (ONNX Runtime 1.x runs it).
ONNX_OPSET = 17


class _Probabilities(torch.nn.Module):
    """The network with its softmax: what the exported graph computes."""

    def __init__(self, model: torch.nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, elevation: torch.Tensor, foot: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.model(elevation, foot), dim=1)


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def _metadata_bytes(metadata: dict[str, str]) -> bytes:
    """ModelProto field 14 (``metadata_props``, repeated StringStringEntryProto ``{key = 1,
    value = 2}``) for each entry: appended to a serialised ModelProto, protobuf merges them."""
    out = bytearray()
    for key, value in metadata.items():
        k, v = key.encode(), value.encode()
        entry = b"\x0a" + _varint(len(k)) + k + b"\x12" + _varint(len(v)) + v
        out += b"\x72" + _varint(len(entry)) + entry
    return bytes(out)


def onnx_available() -> bool:
    """Whether the export can run: PyTorch's ONNX exporter needs the ``onnx`` package (a regular
    dependency; without it :func:`onnx_planner` still plans from a current file, and falls back
    to TorchScript where it would have to export one)."""
    return importlib.util.find_spec("onnx") is not None


def export_onnx(checkpoint: str | Path | Any, path: str | Path | None = None) -> Path:
    """Write the network of ``checkpoint`` (a ``best.pt``, or a
    :class:`~replicate.planner.CnnPlanner` with its eager network) to ``path`` (default: beside
    the checkpoint, ``.onnx``) with its metadata; returns the path, written atomically (a
    temporary file renamed: concurrent exports of the same network leave one whole file).
    Batch size is dynamic. A checkpoint is exported with the selection a planner of it has by
    default (``alpha_d``, ``smoothing``, 0.02 m cells, the first of
    :data:`~replicate.backends.COST_RULES`)."""
    if isinstance(checkpoint, str | Path):
        planner = _CheckpointNetwork(checkpoint)
        path = Path(checkpoint).with_suffix(".onnx") if path is None else path
    else:
        planner = checkpoint
        if path is None:
            raise ValueError("export_onnx needs a path when given a planner")
    model = getattr(planner, "eager", None)
    model = model if model is not None else getattr(planner, "model", None)
    if not isinstance(model, torch.nn.Module) or isinstance(model, torch.jit.ScriptModule):
        raise TypeError("export_onnx needs the planner's eager network (planner.eager)")
    if not onnx_available():
        raise ImportError(
            "export_onnx needs the onnx package, a pinned dependency: "
            "pip install -c requirements.lock -e . (environment.md)"
        )
    n = planner.patch_cells
    config = model.config
    metadata = {
        "format": ONNX_FORMAT,
        "class_table": planner.table.as_dict(),
        "height_range": None if planner.height_range is None else list(planner.height_range),
        "normalisation": {
            "height_offset": config.height_offset,
            "height_scale": config.height_scale,
            "applied": "inside the graph: (elevation - height_offset) / height_scale",
        },
        "patch_cells": n,
        "resolution": planner.resolution,
        "alpha_d": planner.alpha_d,
        "smoothing": planner.smoothing,
        "cost_rule": planner.cost_rule,
        "calibration": None if planner.calibration is None else planner.calibration.as_dict(),
        "model_sha256": state_digest(model.state_dict()),
        "inputs": {
            "elevation": f"(B, 1, {n}, {n}) float32, heights relative to the hip [m], axis 2 = x;"
            " no NaN: clip to height_range, fill missing cells with the map's median",
            "foot": "(B, 2) float32, (C_p, C_r) [1/m]",
        },
        "outputs": {
            "probabilities": f"(B, {config.num_classes}, {n}, {n}) float32, class probabilities;"
            " the last class is infeasible"
        },
    }
    example = (torch.full((1, 1, n, n), config.height_offset), torch.zeros(1, 2))
    encoded = {key: json.dumps(value) for key, value in metadata.items()}

    def write(tmp: Path) -> None:
        training = model.training
        try:
            with torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
                torch.onnx.export(
                    _Probabilities(model).eval(),
                    example,
                    str(tmp),
                    input_names=["elevation", "foot"],
                    output_names=["probabilities"],
                    dynamic_axes={k: {0: "batch"} for k in ("elevation", "foot", "probabilities")},
                    opset_version=ONNX_OPSET,
                    dynamo=False,
                )
        finally:
            model.train(training)  # the exporter restores the wrapper's mode, not the network's
        with tmp.open("ab") as handle:
            handle.write(_metadata_bytes(encoded))

    return atomic_write(path, write)


def is_current(path: str | Path, planner: Any) -> bool:
    """Whether ``path`` is an export, in this format, of ``planner``'s eager network (the
    digest of its weights) with its class table and height range: else it is stale."""
    try:
        meta = read_metadata(path)
    except (OSError, ValueError):  # missing, unreadable, another format or not ONNX at all
        return False
    height_range = None if planner.height_range is None else list(planner.height_range)
    calibration = None if planner.calibration is None else planner.calibration.as_dict()
    return (
        planner.eager is not None
        and meta.get("model_sha256") == state_digest(planner.eager.state_dict())
        and meta.get("class_table") == planner.table.as_dict()
        and meta.get("height_range") == height_range
        and meta.get("calibration") == calibration
    )


def probability_gap(planner: Any, reference: Any, seed: int = 0) -> float:
    """Largest ``|p - p_reference|`` of two planners' class probabilities on four random maps
    (example patches at hip heights 0.44-0.56 m, clipped to the reference's ``height_range``)
    and random feet in the trained range ``[-2.4, 2.4]^2``. ``planner``, ``reference``: CNN
    planners (:class:`~replicate.planner.CnnPlanner`)."""
    rng = np.random.default_rng(seed)
    n = reference.patch_cells
    maps = np.stack([example_patch(rng, n, hip_height=h) for h in (0.44, 0.5, 0.54, 0.56)])
    if reference.height_range is not None:
        maps = np.clip(maps, *reference.height_range)
    x = np.ascontiguousarray(maps[:, None], dtype=np.float32)
    f = rng.uniform(-2.4, 2.4, (len(maps), 2)).astype(np.float32)
    return float(np.abs(planner.probabilities(x, f) - reference.probabilities(x, f)).max())


class _CheckpointNetwork:
    """What :func:`export_onnx` reads of a ``best.pt``: its eager network and the selection a
    planner of it has by default (as ``CnnPlanner.from_checkpoint``)."""

    def __init__(self, path: str | Path) -> None:
        ckpt = load_checkpoint(path)
        settings = checkpoint_settings(ckpt, path)
        self.eager = model_from_checkpoint(ckpt).eval()
        self.model = self.eager
        self.table = settings["table"]
        self.height_range = settings["height_range"]
        self.calibration = settings["calibration"]
        self.patch_cells = self.eager.config.patch_cells
        self.resolution, self.alpha_d, self.smoothing = 0.02, ALPHA_D, SMOOTHING
        self.cost_rule = COST_RULES[0]
