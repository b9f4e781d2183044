"""Eq. 11's loss (paper Sec. IV-C): the class-weighted cross-entropy (eq. 12's weights) with the
ordinal factor of the authors' code and the optional expected squared class distance, and the
validation metrics it is watched by (the loss as trained, pixel accuracy, eq. 13's RMSE)."""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from replicate.model import FootholdNet
from replicate.training.batches import PatchBatches
from replicate.training.config import TrainConfig, autocast, layout

__all__ = ["class_weights_for", "evaluate_loss", "loss_terms", "weighted_loss"]


def weighted_loss(
    logits: torch.Tensor,
    target: torch.Tensor,
    weights: torch.Tensor,
    ordinal: bool = True,
    distance: float = 0.0,
) -> torch.Tensor:
    """Eq. 11: ``-sum_i w_i log p_i(y_i) / sum_i w_i`` over pixels, ``w_i = w_{y_i}`` (eq. 12),
    times ``|argmax_i - y_i| + 1`` when ``ordinal``; plus ``distance`` times
    ``sum_i w_i sum_k p_ik (k - y_i)^2 / sum_i w_i``, the expected squared class distance.

    ``logits`` (B, C, H, W), ``target`` (B, H, W) class indices, ``weights`` (C,).
    """
    weighted, total = loss_terms(logits, target, weights, ordinal, distance)
    return weighted / total


def loss_terms(
    logits: torch.Tensor,
    target: torch.Tensor,
    weights: torch.Tensor,
    ordinal: bool,
    distance: float = 0.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The loss's numerator (eq. 11's ``sum_i w_i (-log p_i(y_i))``, plus the distance term) and
    its denominator ``sum_i w_i``."""
    logits = logits.float()
    log_p = F.log_softmax(logits, dim=1)
    per_pixel = -log_p.gather(1, target[:, None]).squeeze(1)  # (B, H, W)
    if distance > 0:
        k = torch.arange(logits.shape[1], device=logits.device, dtype=logits.dtype)
        squared = (k[None, :, None, None] - target[:, None].to(logits.dtype)) ** 2
        per_pixel = per_pixel + distance * (log_p.exp() * squared).sum(dim=1)
    w = weights[target]
    if ordinal:
        w = w * ((logits.argmax(dim=1) - target).abs() + 1).to(w.dtype)
    return (w * per_pixel).sum(), w.sum()


def evaluate_loss(
    model: FootholdNet,
    batches: PatchBatches,
    patches: np.ndarray,
    weights: torch.Tensor,
    config: TrainConfig,
    device: torch.device,
    chunk: int = 8,
) -> tuple[float, float, float]:
    """Validation loss (as trained: eq. 11 and the distance term, pixel-weighted over the
    patches' rows), pixel accuracy and eq. 13's RMSE [classes], on ``patches`` with all their
    feet (every map has the same cells, so eq. 13's mean of map means is the pixel mean)."""
    model.eval()
    num = den = correct = total = squared = 0.0
    with torch.inference_mode(), autocast(config, device):
        for start in range(0, len(patches), chunk):
            x, f, y = batches.batch(patches[start : start + chunk], None, device)
            logits = model.forward_grouped(layout(x, config), f)
            weighted, total_w = loss_terms(
                logits, y, weights, config.ordinal_loss, config.distance_loss
            )
            num += float(weighted)
            den += float(total_w)
            pred = logits.argmax(dim=1)
            correct += float((pred == y).sum())
            squared += float(((pred - y).double() ** 2).sum())
            total += y.numel()
    return num / max(den, 1e-12), correct / max(total, 1), math.sqrt(squared / max(total, 1))


def class_weights_for(config: TrainConfig, eq12: np.ndarray) -> np.ndarray:
    """The per-class weights training uses: eq. 12's (``class_weighting="eq12"``) or ones."""
    eq12 = np.asarray(eq12, dtype=np.float64)
    return np.ones_like(eq12) if config.class_weighting == "equal" else eq12
