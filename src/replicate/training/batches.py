"""The training data, batch by batch: the patches of a split with their rows (one per foot),
grouped by patch (the encoder runs once per patch), each epoch's order and each step's feet drawn
from the seed; random batches for the BatchNorm recalibration pass (an ablation)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np
import torch

from replicate.model import FootholdNet
from replicate.rebalance import ClassTable
from replicate.shards import Dataset
from replicate.training.config import TrainConfig, layout

__all__ = ["PatchBatches", "random_batches", "recalibrate_batchnorm"]


class PatchBatches:
    """The patches of one split, each with its rows (one per foot), gathered from the dataset's
    memory maps batch by batch."""

    def __init__(self, data: Dataset, split: str, table: ClassTable) -> None:
        self.data = data
        rows = data.rows(split)
        patch = np.concatenate([np.asarray(p) for p in data.column("patch_id")])[rows]
        order = np.lexsort((rows, patch))  # rows of a patch together, in dataset order
        rows, patch = rows[order], patch[order]
        count = np.unique(patch, return_counts=True)[1]
        if len(count) and (count != count[0]).any():
            raise ValueError(f"the patches of split {split!r} carry different numbers of feet")
        self.feet = int(count[0]) if len(count) else 0
        self.groups = rows.reshape(-1, self.feet) if len(count) else np.zeros((0, 0), np.int64)
        self.lookup = torch.from_numpy(table.lookup.astype(np.int64))

    def __len__(self) -> int:
        return len(self.groups)

    def batch(
        self, patches: np.ndarray, feet: np.ndarray | None, device: torch.device
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(elevation (P, 1, 40, 40), feet (P, F, 2), classes (P * F, 40, 40))`` of the
        patches ``patches`` (indices into :attr:`groups`) with foot columns ``feet (P, F)``
        (all feet: None), on ``device``."""
        groups = self.groups[patches]
        if feet is not None:
            groups = np.take_along_axis(groups, feet, axis=1)
        p, f = groups.shape
        inputs, foot, labels = self.data.gather(groups.ravel())
        x = torch.from_numpy(inputs[::f].astype(np.float32))[:, None]
        feet_t = torch.from_numpy(foot).reshape(p, f, 2)
        y = self.lookup[torch.from_numpy(labels.astype(np.int64))]
        return x.to(device), feet_t.to(device), y.to(device)

    def epoch_order(self, seed: int, epoch: int) -> np.ndarray:
        """The patches of an epoch: a permutation drawn from ``(seed, epoch)``."""
        return np.random.default_rng([seed, 5, epoch]).permutation(len(self))

    def step_feet(self, seed: int, epoch: int, step: int, patches: int, count: int) -> np.ndarray:
        """The foot columns of a step's patches ``(patches, count)``: all feet in order when
        ``count`` covers them, else a subset drawn from ``(seed, epoch, step)``."""
        if count >= self.feet:
            return np.broadcast_to(np.arange(self.feet), (patches, self.feet))
        rng = np.random.default_rng([seed, 6, epoch, step])
        return np.sort(rng.random((patches, self.feet)).argsort(axis=1)[:, :count], axis=1)


def random_batches(
    batches: PatchBatches, steps: int, config: TrainConfig, device: torch.device, seed: int = 0
) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
    """``steps`` batches ``(elevation, feet)`` of ``config``'s layout (``patches_per_batch``
    distinct patches x ``feet_per_patch`` feet), drawn from ``seed``, for
    :func:`recalibrate_batchnorm`."""
    feet = min(config.feet_per_patch, batches.feet)
    rng = np.random.default_rng([seed, 8])
    for step in range(steps):
        ids = np.sort(rng.choice(len(batches), config.patches_per_batch, replace=False))
        x, f, _ = batches.batch(ids, batches.step_feet(seed, 0, step, len(ids), feet), device)
        yield layout(x, config), f


def recalibrate_batchnorm(
    model: FootholdNet, inputs: Iterable[tuple[torch.Tensor, torch.Tensor]]
) -> FootholdNet:
    """Replace every BatchNorm's running statistics of ``model`` (in place) by their average
    over training-mode forward passes of ``inputs`` (``(elevation (P, 1, 40, 40), feet
    (P, F, 2))`` batches, :func:`random_batches`), without gradients: population statistics
    instead of the exponential average over the last steps of training (momentum 0.3)."""
    norms = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    momenta = [m.momentum for m in norms]
    for m in norms:
        m.reset_running_stats()
        m.momentum = None  # cumulative average
    passes = 0
    model.train()
    for m in model.modules():  # the statistics of the network as evaluated: no dropout
        if isinstance(m, torch.nn.Dropout):
            m.eval()
    try:
        with torch.no_grad():
            for x, f in inputs:
                model.forward_grouped(x, f)
                passes += 1
    finally:
        for m, momentum in zip(norms, momenta, strict=True):
            m.momentum = momentum
        model.eval()
    if not passes:
        raise ValueError("recalibrate_batchnorm needs at least one batch")
    return model
