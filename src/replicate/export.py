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

Planning from it needs neither the training code nor PyTorch's model code::

    from replicate.export import OnnxPlanner
    planner = OnnxPlanner("data/default/model/best.onnx")
    choice = planner.plan(elevation, nominal, foot, leg="LF")   # as CnnPlanner.plan

which does what :class:`replicate.planner.CnnPlanner` does with ``best.pt`` (the same inputs'
filling, the expected cost from the class table by the file's ``cost_rule``, the 5 x 5
smoothing, the distance term and the argmin): its cost maps equal the eager network's within
1e-5 (a test). Missing cells (NaN) and cells outside ``height_range`` are infeasible; before the
network, heights are clipped to ``height_range`` and missing cells are filled with the map's
median of the valid ones.

The CNN planner's backends (:data:`BACKENDS`, ``CnnPlanner.from_checkpoint(path, backend=...)``):
ONNX Runtime by default (:func:`onnx_planner`: the fastest path whose probabilities stay within
:data:`OUTPUT_TOLERANCE` of the eager network's; environment.md, "Planning latency"), the frozen
TorchScript graph as its fallback and the speed reference, the eager network as the reference
for the outputs.

The metadata is written without the ``onnx`` package (appended protobuf fields of the ModelProto,
:func:`_metadata_bytes`) and read back without it (:func:`read_metadata`); the export itself
needs ``onnx`` (PyTorch's exporter), running the graph ``onnxruntime``, both regular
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

from replicate.checkpoint import state_digest
from replicate.monotone import MonotoneMap
from replicate.planner import CnnPlanner
from replicate.rebalance import ClassTable
from replicate.storage import atomic_write

__all__ = [
    "BACKENDS",
    "METADATA_KEYS",
    "ONNX_FORMAT",
    "ONNX_OPSET",
    "OUTPUT_TOLERANCE",
    "OnnxPlanner",
    "check_backend",
    "export_onnx",
    "is_current",
    "onnx_available",
    "onnx_planner",
    "probability_gap",
    "read_metadata",
]

#: The opset the graph is exported with (ONNX Runtime 1.x runs it).
ONNX_OPSET = 17
#: The file's format tag (``metadata["format"]``).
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
#: The CNN planner's backends, the default first (:meth:`CnnPlanner.from_checkpoint`).
BACKENDS = ("onnxruntime", "torchscript", "eager")
#: A backend stands in for the eager network when its probabilities stay this close to eager's.
OUTPUT_TOLERANCE = 1e-5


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


def onnx_available() -> bool:
    """Whether the export can run: PyTorch's ONNX exporter needs the ``onnx`` package (a regular
    dependency; without it :func:`onnx_planner` still plans from a current file, and falls back
    to TorchScript where it would have to export one)."""
    return importlib.util.find_spec("onnx") is not None


def export_onnx(checkpoint: str | Path | CnnPlanner, path: str | Path | None = None) -> Path:
    """Write the network of ``checkpoint`` (a ``best.pt``, or a :class:`CnnPlanner` with its
    eager network) to ``path`` (default: beside the checkpoint, ``.onnx``) with its metadata;
    returns the path, written atomically (a temporary file renamed: concurrent exports of the
    same network leave one whole file). Batch size is dynamic."""
    if isinstance(checkpoint, CnnPlanner):
        planner = checkpoint
        if path is None:
            raise ValueError("export_onnx needs a path when given a planner")
    else:
        planner = CnnPlanner.from_checkpoint(checkpoint, optimise=False)
        path = Path(checkpoint).with_suffix(".onnx") if path is None else path
    model = planner.eager if planner.eager is not None else planner.model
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


def is_current(path: str | Path, planner: CnnPlanner) -> bool:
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


def probability_gap(planner: CnnPlanner, reference: CnnPlanner, seed: int = 0) -> float:
    """Largest ``|p - p_reference|`` of two planners' class probabilities on four random maps
    (example patches at hip heights 0.44-0.56 m, clipped to the reference's ``height_range``)
    and random feet in the trained range ``[-2.4, 2.4]^2``."""
    from replicate.terrain import example_patch

    rng = np.random.default_rng(seed)
    n = reference.patch_cells
    maps = np.stack([example_patch(rng, n, hip_height=h) for h in (0.44, 0.5, 0.54, 0.56)])
    if reference.height_range is not None:
        maps = np.clip(maps, *reference.height_range)
    x = np.ascontiguousarray(maps[:, None], dtype=np.float32)
    f = rng.uniform(-2.4, 2.4, (len(maps), 2)).astype(np.float32)
    return float(np.abs(planner.probabilities(x, f) - reference.probabilities(x, f)).max())


def onnx_planner(checkpoint: str | Path, **selection) -> CnnPlanner:
    """The default CNN planner of a ``best.pt``: :class:`OnnxPlanner` on ``best.onnx`` beside it,
    exported first (:func:`export_onnx`, atomically) when missing or stale (:func:`is_current`),
    then checked against the eager network (:func:`probability_gap` <= :data:`OUTPUT_TOLERANCE`).
    If any of it fails (``onnxruntime`` or ``onnx`` missing or broken, the folder read-only, a
    larger gap), the frozen TorchScript planner, with a ``RuntimeWarning`` that names the
    reason. ``selection``: :class:`~replicate.planner.CnnPlanner`'s keywords (``threads`` is the
    runtime's intra-op threads either way)."""
    reference = CnnPlanner.from_checkpoint(checkpoint, backend="eager")
    if reference.calibration is not None:  # the checkpoint's, as the other backends take it
        selection.setdefault("calibration", reference.calibration)
    # A bad keyword or value raises here, as on the other backends, not as a fallback.
    CnnPlanner(reference.model, reference.table, patch_cells=reference.patch_cells, **selection)
    path = Path(checkpoint).with_suffix(".onnx")
    try:
        if not is_current(path, reference):
            export_onnx(reference, path)
        planner = OnnxPlanner(path, **selection)
        gap = probability_gap(planner, reference)
        if not gap <= OUTPUT_TOLERANCE:
            raise ValueError(
                f"its probabilities differ from the eager network's by {gap:.1e} "
                f"(> {OUTPUT_TOLERANCE:.0e})"
            )
    except Exception as err:  # ONNX Runtime's own errors derive from Exception alone
        warnings.warn(
            f"{path}: ONNX Runtime cannot plan ({type(err).__name__}: {err}); falling back to "
            "TorchScript",
            RuntimeWarning,
            stacklevel=3,
        )
        return CnnPlanner.from_checkpoint(checkpoint, backend="torchscript", **selection)
    planner.eager = reference.eager
    return planner


class OnnxPlanner(CnnPlanner):
    """:class:`~replicate.planner.CnnPlanner` on an exported ``best.onnx``, run by ONNX Runtime;
    everything it needs is in the file (:func:`export_onnx`). ``threads``: ONNX Runtime's
    intra-op threads, one by default (environment.md, "Planning latency"; ``None``: ONNX
    Runtime's own, one per core). ``eager``: the network it was exported from when known
    (:func:`onnx_planner` sets it), else ``None``."""

    backend = "onnxruntime"

    def __init__(self, path: str | Path, threads: int | None = 1, **selection) -> None:
        if threads is not None and (not isinstance(threads, int) or threads < 1):
            raise ValueError(f"threads must be a positive int or None, got {threads!r}")
        self.path = Path(path)
        self.metadata = read_metadata(self.path)
        self.session = _session(self.path, threads)
        meta = self.metadata
        height_range = meta["height_range"]
        selection.setdefault("height_range", None if height_range is None else tuple(height_range))
        selection.setdefault("alpha_d", meta["alpha_d"])
        selection.setdefault("smoothing", meta["smoothing"])
        selection.setdefault("resolution", meta["resolution"])
        if "cost_rule" in meta:
            selection.setdefault("cost_rule", meta["cost_rule"])
        if meta.get("calibration") is not None:
            selection.setdefault("calibration", MonotoneMap.from_dict(meta["calibration"]))
        super().__init__(
            _NoModel(),
            ClassTable.from_dict(meta["class_table"]),
            patch_cells=meta["patch_cells"],
            threads=None,  # PyTorch does not run here
            **selection,
        )
        self.threads = threads

    def probabilities(self, elevations: np.ndarray, feet: np.ndarray) -> np.ndarray:
        return self.session.run(["probabilities"], {"elevation": elevations, "foot": feet})[0]

    def __getstate__(self) -> dict[str, Any]:
        """Pickled and deep-copied (``dataclasses.asdict`` of a walk's config) without the
        session, which cannot be: it is opened again from the file."""
        state = self.__dict__.copy()
        del state["session"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.session = _session(self.path, self.threads)


def _session(path: Path, threads: int | None) -> Any:
    """An ONNX Runtime CPU session on ``path``, ``threads`` intra-op threads (``None``: ONNX
    Runtime's own, one per core), one inter-op thread, every graph optimisation."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 0 if threads is None else threads
    options.inter_op_num_threads = 1
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


class _NoModel(torch.nn.Module):
    """Stands in for the network of an :class:`OnnxPlanner` (ONNX Runtime runs the graph)."""

    def forward(self, *args: Any) -> torch.Tensor:  # pragma: no cover - never called
        raise RuntimeError("an OnnxPlanner runs its graph with ONNX Runtime")
