"""What a training run is configured by (paper Table II; the profiles' training fields): the
configuration, the history's columns, the class weightings, and where and in which number format
it runs (the device, bf16 autocast on a CPU with native bf16, channels_last)."""

from __future__ import annotations

import contextlib
import functools
from dataclasses import dataclass, fields
from pathlib import Path

import torch

from replicate.profiles import Profile, get_profile

__all__ = [
    "CLASS_WEIGHTINGS",
    "HISTORY_FIELDS",
    "TrainConfig",
    "autocast",
    "default_device",
    "layout",
    "native_bf16",
    "uses_bf16",
]

HISTORY_FIELDS = (
    "step",
    "epoch",
    "train_loss",
    "val_loss",
    "val_accuracy",
    "val_rmse",
    "lr",
    "seconds",
)
CLASS_WEIGHTINGS = ("eq12", "equal")


@dataclass(frozen=True)
class TrainConfig:
    """Training settings, named as the :class:`~replicate.profiles.Profile`'s fields (units and
    reasons there); built from a profile by :meth:`from_profile`."""

    seed: int = 0
    train_steps: int = 2000  # optimiser steps: the budget
    patches_per_batch: int = 8
    feet_per_patch: int = 13  # capped at the feet a patch has
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    lr_schedule: str = "cosine"  # warm-up + cosine to zero per step, or "constant"
    warmup_steps: int = 100
    validation_every: int = 250  # [steps]
    validation_patches: int = 150
    early_stopping_patience: int = 0  # [validations] without improvement; 0 = off
    train_minutes: float = 0.0  # [min] safety net, 0 = none
    ordinal_loss: bool = True
    distance_loss: float = 0.0  # lambda of the expected squared class distance
    class_weighting: str = "eq12"  # eq. 12's class weights, or "equal"
    dropout: float = 0.0
    channels_last: bool = True
    train_bf16: bool = True  # bf16 autocast where the CPU has native bf16

    @classmethod
    def from_profile(cls, profile: str | Profile) -> TrainConfig:
        p = get_profile(profile) if isinstance(profile, str) else profile
        return cls(**{f.name: getattr(p, f.name) for f in fields(cls)})

    def __post_init__(self) -> None:
        if self.lr_schedule not in ("cosine", "constant"):
            raise ValueError(
                f"lr_schedule must be 'cosine' or 'constant', got {self.lr_schedule!r}"
            )
        if self.class_weighting not in CLASS_WEIGHTINGS:
            raise ValueError(
                f"class_weighting must be one of {CLASS_WEIGHTINGS}, got {self.class_weighting!r}"
            )
        for name in ("train_steps", "patches_per_batch", "feet_per_patch", "validation_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.warmup_steps < 0 or self.validation_patches < 1:
            raise ValueError("warmup_steps must be >= 0 and validation_patches >= 1")
        if not 0.0 <= self.dropout < 1.0 or self.distance_loss < 0:
            raise ValueError("dropout must be in [0, 1) and distance_loss >= 0")


def default_device() -> torch.device:
    """CUDA when available, else the CPU."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


@functools.lru_cache(maxsize=1)
def native_bf16() -> bool:
    """Whether this CPU has native bf16 arithmetic (AVX512-BF16 or AMX-BF16 in /proc/cpuinfo):
    only there does bf16 autocast speed training up."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return " avx512_bf16" in flags or " amx_bf16" in flags


def uses_bf16(config: TrainConfig, device: torch.device) -> bool:
    """Whether training autocasts to bf16: asked for, on the CPU, and the CPU has native bf16."""
    return config.train_bf16 and device.type == "cpu" and native_bf16()


def autocast(config: TrainConfig, device: torch.device) -> contextlib.AbstractContextManager:
    """bf16 autocast when :func:`uses_bf16`, else nothing."""
    if uses_bf16(config, device):
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return contextlib.nullcontext()


def layout(x: torch.Tensor, config: TrainConfig) -> torch.Tensor:
    """``x`` in the memory format training runs in (``channels_last`` or as it is)."""
    return x.contiguous(memory_format=torch.channels_last) if config.channels_last else x
