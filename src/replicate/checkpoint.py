"""Checkpoints of the foothold network: format, atomic save, safe load, model from checkpoint.

A checkpoint (``best.pt``, ``last.pt``) is a dict of plain tensors and Python values, written
atomically and read with ``torch.load(weights_only=True)``: loading never executes pickled code.
It carries everything inference needs without the training code: the model's config and weights,
the class table, and the labels' spec (:class:`replicate.labels.LabelSpec`, the same dict as the
dataset's ``metadata.json``), plus the training state for resuming.
"""

from __future__ import annotations

import hashlib
import io
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from replicate.model import FootholdNet
from replicate.storage import atomic_write_bytes

__all__ = [
    "CHECKPOINT_FORMAT",
    "TRAINING_STATE",
    "CheckpointError",
    "load_checkpoint",
    "model_from_checkpoint",
    "model_sha256",
    "save_checkpoint",
    "save_network",
    "state_digest",
]

CHECKPOINT_FORMAT = "replicate.FootholdNet/3"  # 3: label_spec (eq. 9's spec, as the dataset's)


class CheckpointError(ValueError):
    """A checkpoint file is truncated, foreign or of another format."""


def _plain(value: Any) -> Any:
    """NumPy scalars to Python numbers, recursively (``weights_only`` loading accepts no NumPy)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_plain(v) for v in value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def state_digest(state: dict[str, torch.Tensor]) -> str:
    """SHA-256 over a state dict's names, dtypes, shapes and bytes (in key order)."""
    digest = hashlib.sha256()
    for name in sorted(state):
        tensor = state[name].detach().cpu().contiguous().reshape(-1)
        digest.update(f"{name}|{tensor.dtype}|{tuple(tensor.shape)}|".encode())
        digest.update(tensor.view(torch.uint8).numpy().tobytes() if tensor.numel() else b"")
    return digest.hexdigest()


def save_checkpoint(path: Path, payload: dict[str, Any]) -> Path:
    """Write a checkpoint atomically (plain tensors and Python values only), with the SHA-256 of
    its weights (``model_sha256``), verified on load."""
    payload = dict(payload)
    if "model_state" in payload:
        payload["model_sha256"] = state_digest(payload["model_state"])
    buffer = io.BytesIO()
    torch.save(_plain(payload), buffer)
    return atomic_write_bytes(path, buffer.getvalue())


#: What only resuming the training needs: dropped from a network that is handed on to planners.
TRAINING_STATE = ("optimizer", "scheduler", "rng")


def save_network(checkpoint: str | Path, path: Path) -> Path:
    """``checkpoint`` without its :data:`TRAINING_STATE`, written atomically to ``path``: the
    same network, class table and calibration for every planner, at a third of the size (the
    study commits its network this way, ``replicate.study``)."""
    payload = load_checkpoint(checkpoint)
    return save_checkpoint(path, {k: v for k, v in payload.items() if k not in TRAINING_STATE})


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint with ``weights_only=True``; a truncated or foreign file raises
    :class:`CheckpointError` (never executes pickled code)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        payload = torch.load(path, map_location=device, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, zipfile.BadZipFile, OSError) as err:
        raise CheckpointError(
            f"{path} is not a readable checkpoint (truncated or foreign): {err}"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint (found {found!r})")
    if "model_state" in payload:
        recorded = payload.get("model_sha256")
        if recorded != state_digest(payload["model_state"]):
            raise CheckpointError(
                f"{path}: the weights do not match their recorded SHA-256 (the file was altered "
                "or damaged after it was written); retrain or restore the file"
            )
    return payload


def model_sha256(path: str | Path | None) -> str | None:
    """The SHA-256 of a checkpoint's weights (:func:`state_digest`, recorded in the file and
    verified on load): which network a result walked or scored with, whatever the file's name,
    path or training state. ``None`` for no checkpoint."""
    if path is None:
        return None
    return load_checkpoint(path)["model_sha256"]


def model_from_checkpoint(payload: dict[str, Any]) -> FootholdNet:
    """The network of a checkpoint, in eval mode; :class:`CheckpointError` saying what differs
    when its config, weights and class table do not fit together."""
    try:
        model = FootholdNet(**payload["model_config"])
    except (KeyError, TypeError, ValueError) as err:
        message = f"the checkpoint's model_config is not a FootholdNet's: {err}"
        raise CheckpointError(message) from None
    try:
        model.load_state_dict(payload["model_state"])
    except (KeyError, RuntimeError) as err:
        first = str(err).strip().splitlines()
        raise CheckpointError(
            "the checkpoint's weights do not fit its model_config (another architecture): "
            + " ".join(line.strip() for line in first[:3])
        ) from None
    table = payload.get("class_table")
    if table is not None and len(table["lower"]) != model.config.num_classes:
        raise CheckpointError(
            f"the checkpoint's network has {model.config.num_classes} classes but its class table "
            f"{len(table['lower'])}"
        )
    return model.eval()
