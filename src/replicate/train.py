"""Training the foothold network (paper Sec. IV-C, eq. 11, Table II).

Loss: the weighted cross-entropy of eq. 11, each pixel weighted by its true class's weight (eq. 12,
from the rebalancing) times, as in the authors' code, the ordinal factor ``|argmax - label| + 1``
(an option, on by default), normalised by the sum of the weights; optionally plus
``distance_loss`` times the expected squared class distance ``sum_k p_k (k - y)^2`` under the
same weights, which targets eq. 13's RMSE directly (0 in the ``paper`` profile).

Budget: a fixed number of optimiser steps (``train_steps``), the same work on any CPU; the
learning rate warms up linearly over ``warmup_steps`` and decays per step by a cosine to zero at
the end of the budget (``lr_schedule="cosine"``), or stays constant (``"constant"``, Table II).
``train_minutes`` > 0 is a safety net only: it stops a run that is too slow and says so loudly.

Batches are grouped by patch: ``patches_per_batch`` patches, each with ``feet_per_patch`` of its
feet, so the foot-independent encoder runs once per patch
(:meth:`replicate.model.FootholdNet.forward_grouped`). The ``default`` profile takes 32 patches
with one foot each (the ablation's best per second), the ``paper`` profile 8 patches with one
foot each, Table II's batch of 8. ``channels_last`` and bf16 autocast (only on a CPU
with native bf16 instructions, :func:`native_bf16`) are speed options.

Class weights: eq. 12's, from the rebalancing (``class_weighting="eq12"``), or all equal
(``"equal"``, an ablation of how much eq. 12's low weight on the infeasible class costs at the
feasibility border).

Validation: every ``validation_every`` steps (and at the end) on a fixed subset of
``validation_patches`` validation patches with all their feet: the loss as trained, the pixel
accuracy and eq. 13's RMSE; ``best.pt`` keeps the lowest validation RMSE (the paper's metric),
``last.pt`` the latest state. Early stopping after ``early_stopping_patience`` validations
without a lower RMSE (0 = off). :func:`recalibrate_batchnorm` replaces a network's BatchNorm
running statistics by population ones (an ablation; not part of training).

Determinism: the model is initialised from the seed; each epoch's patch order is a permutation
drawn from ``(seed, epoch)`` and a step's feet from ``(seed, epoch, step)``; dropout draws from
torch's global generator, whose state is saved with every checkpoint. ``train(..., resume=True)``
therefore continues an interrupted run to the same weights as an uninterrupted one.

Checkpoints (:mod:`replicate.checkpoint`) hold plain tensors and Python values only, are written
atomically and are read with ``torch.load(weights_only=True)``.

Several GPUs: launched by ``torchrun`` (``WORLD_SIZE`` > 1), :func:`train` runs PyTorch's
distributed data parallel: each process takes its own ``patches_per_batch`` patches of a step (so
one step sees ``WORLD_SIZE`` times as many; the learning rate is not rescaled), gradients are
averaged, rank 0 writes the checkpoints and the history, and rank 0's stopping decision is
broadcast. ``python -m replicate.train --profile paper`` is the entry point.

The parts live in :mod:`replicate.training` (the configuration, the batches, the loss, the
distributed run); this module is the training loop and re-exports their public names.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from replicate.checkpoint import CHECKPOINT_FORMAT, load_checkpoint, save_checkpoint
from replicate.cli import plain_text
from replicate.model import FootholdNet
from replicate.paths import data_dir
from replicate.profiles import get_profile
from replicate.progress import progress_bar
from replicate.rebalance import read_classes
from replicate.shards import Dataset
from replicate.storage import atomic_write, package_versions
from replicate.training.batches import PatchBatches, random_batches, recalibrate_batchnorm
from replicate.training.config import (
    CLASS_WEIGHTINGS,
    HISTORY_FIELDS,
    TrainConfig,
    autocast,
    default_device,
    layout,
    native_bf16,
    uses_bf16,
)
from replicate.training.distributed import (
    GroupedForward,
    finish_distributed,
    grouped_forward,
    start_distributed,
)
from replicate.training.loss import class_weights_for, evaluate_loss, weighted_loss

__all__ = [
    "CLASS_WEIGHTINGS",
    "HISTORY_FIELDS",
    "PatchBatches",
    "TrainConfig",
    "checkpoint_payload",
    "class_weights_for",
    "default_device",
    "evaluate_loss",
    "learning_rate_factor",
    "main",
    "native_bf16",
    "random_batches",
    "recalibrate_batchnorm",
    "stop_reason",
    "train",
    "train_step",
    "uses_bf16",
    "weighted_loss",
]


def learning_rate_factor(step: int, config: TrainConfig) -> float:
    """The factor on the learning rate at (0-based) ``step``: linear warm-up over
    ``warmup_steps``, then a cosine from 1 to 0 at ``train_steps`` (``"cosine"``), or 1."""
    if config.lr_schedule == "constant":
        return 1.0
    if step < config.warmup_steps:
        return (step + 1) / (config.warmup_steps + 1)
    span = max(config.train_steps - config.warmup_steps, 1)
    return 0.5 * (1.0 + math.cos(math.pi * min(step - config.warmup_steps, span) / span))


def _write_history(path: Path, history: list[dict[str, float]]) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=HISTORY_FIELDS)
            writer.writeheader()
            writer.writerows(history)

    atomic_write(path, write)


def stop_reason(step: int, stale: int, elapsed_s: float, config: TrainConfig) -> str | None:
    """Why training ends after (0-based) ``step``, or ``None`` to go on: the step budget
    (``"steps"``), ``early_stopping_patience`` validations without a lower validation RMSE
    (``"early stopping"``, when the patience is > 0), or the wall-time safety net
    (``"time budget"``, when ``train_minutes`` > 0)."""
    if step + 1 >= config.train_steps:
        return "steps"
    if config.early_stopping_patience > 0 and stale >= config.early_stopping_patience:
        return "early stopping"
    if config.train_minutes > 0 and elapsed_s >= 60 * config.train_minutes:
        return "time budget"
    return None


@dataclass
class _Run:
    """The mutable state of a training run (what ``last.pt`` saves besides the weights)."""

    history: list[dict[str, float]]
    best: dict[str, float]  # {"step": 0-based step of the lowest validation RMSE, "val_rmse",
    # "val_loss"}
    start_step: int = 0
    finished: bool = False
    reason: str | None = None

    @property
    def elapsed(self) -> float:
        return sum(h["seconds"] for h in self.history)

    @property
    def stale(self) -> int:
        """Validations since the lowest validation RMSE."""
        steps = [h["step"] for h in self.history]
        return len([s for s in steps if s - 1 > self.best["step"]])


def _resume(
    path: Path,
    identity: dict[str, Any],
    model: FootholdNet,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    device: torch.device,
) -> _Run:
    """Load ``last.pt`` into the model, optimiser, scheduler and torch's RNG; its run state."""
    state = load_checkpoint(path, device)
    if {k: state.get(k) for k in identity} != identity:
        raise ValueError(f"{path} is from another dataset or config; delete it to restart")
    model.load_state_dict(state["model_state"])
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    torch.set_rng_state(state["rng"])
    return _Run(
        state["history"],
        state["best"],
        state["step"] + 1,
        bool(state.get("finished")),
        state.get("stop_reason"),
    )


def train_step(
    net: torch.nn.Module,
    batch: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    optimizer: torch.optim.Optimizer,
    weights: torch.Tensor,
    config: TrainConfig,
    device: torch.device,
) -> torch.Tensor:
    """One AdamW step on a grouped batch; returns the (detached) loss."""
    x, f, y = batch
    net.train()
    optimizer.zero_grad(set_to_none=True)
    with autocast(config, device):
        logits = grouped_forward(net)(layout(x, config), f)
    loss = weighted_loss(logits, y, weights, config.ordinal_loss, config.distance_loss)
    if not torch.isfinite(loss):
        raise FloatingPointError(f"non-finite training loss ({float(loss.detach())})")
    loss.backward()
    optimizer.step()
    return loss.detach()


def checkpoint_payload(
    base: dict[str, Any],
    model: FootholdNet,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    step: int,
    run: _Run,
) -> dict[str, Any]:
    """What ``best.pt`` and ``last.pt`` hold after ``step``: ``base`` (format, model config,
    class table, label spec, height range, versions, identity) plus the weights and the
    training state."""
    return {
        **base,
        "model_state": model.state_dict(),
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict(),
        "rng": torch.get_rng_state(),
        "step": step,
        "history": run.history,
        "best": run.best,
        "finished": run.finished,
        "stop_reason": run.reason,
    }


def train(
    dataset_dir: str | Path,
    out_dir: str | Path,
    config: TrainConfig,
    resume: bool = True,
    device: torch.device | str | None = None,
    progress: bool = True,
    stop_after_steps: int | None = None,
) -> Path:
    """Train on ``dataset_dir`` into ``out_dir`` (``best.pt``, ``last.pt``, ``history.csv``).

    With ``resume`` and a ``last.pt`` of the same dataset and config, training continues where it
    stopped (at its last validation). ``stop_after_steps`` ends this call at the first
    validation at or after that many steps (to test resuming). Returns ``best.pt``.
    """
    world, rank, started = start_distributed(device)
    if device is None and world > 1 and torch.cuda.is_available():
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
    device = torch.device(device) if device is not None else default_device()
    if device.type == "cuda":
        torch.cuda.set_device(device)
    progress = progress and rank == 0
    dataset_dir, out_dir = Path(dataset_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # What training reads is checked first: every shard's SHA-256 (about 1 s per GB), then
    # finite heights and feet; a damaged shard raises CorruptShard with its rebuild command.
    data = Dataset(dataset_dir, verify=True)
    height_range = data.check_inputs("train")
    table, class_weights = read_classes(dataset_dir, data.metadata["config_key"])
    class_weights = class_weights_for(config, class_weights)
    weights = torch.tensor(class_weights, dtype=torch.float32, device=device)
    train_patches, val_patches = (
        PatchBatches(data, "train", table),
        PatchBatches(data, "val", table),
    )
    if not len(train_patches) or not len(val_patches):
        raise ValueError(f"{dataset_dir} has an empty train or validation split")
    per_step = config.patches_per_batch * world
    steps_per_epoch = len(train_patches) // per_step
    if steps_per_epoch < 1:
        raise ValueError(
            f"{len(train_patches)} training patches cannot fill one step of {per_step} patches"
        )
    validation = np.random.default_rng([config.seed, 7]).permutation(len(val_patches))
    validation = np.sort(validation[: config.validation_patches])
    feet = min(config.feet_per_patch, train_patches.feet)

    torch.manual_seed(config.seed)
    model = FootholdNet(num_classes=table.n_classes, dropout=config.dropout).to(device)
    if config.channels_last:
        model = model.to(memory_format=torch.channels_last)
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    scheduler = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda step: learning_rate_factor(step, config)
    )
    last_path, best_path = out_dir / "last.pt", out_dir / "best.pt"
    identity = {"dataset_key": data.metadata["config_key"], "train_config": asdict(config)}
    run = _Run([], {"step": -1, "val_rmse": math.inf, "val_loss": math.inf})
    if resume and last_path.exists():
        run = _resume(last_path, identity, model, optimizer, scheduler, device)
        if run.finished:
            finish_distributed(started)
            return _written(best_path)
    net = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(
            GroupedForward(model), device_ids=[device.index] if device.type == "cuda" else None
        )
    base = {
        "format": CHECKPOINT_FORMAT,
        "model_config": model.config_dict(),
        "class_table": table.as_dict(),
        "class_weights": class_weights.tolist(),
        "label_spec": data.label_spec.as_dict(),
        "height_range": list(height_range),  # [m] hip-relative heights of the training inputs
        "bf16": uses_bf16(config, device),
        "versions": package_versions(),
        **identity,
    }
    if progress:
        print(
            f"training {config.train_steps} steps of {config.patches_per_batch} patches x {feet} "
            f"feet on {device}; bf16 autocast: {'on' if base['bf16'] else 'off'} (native bf16: "
            f"{native_bf16()}); channels_last: {config.channels_last}"
        )
    bar = progress_bar(
        total=config.train_steps,
        initial=run.start_step,
        desc="training",
        unit="step",
        disable=not progress,
    )
    t0, since, losses = time.perf_counter(), run.start_step, []
    try:
        for step in range(run.start_step, config.train_steps):
            epoch, position = divmod(step, steps_per_epoch)
            order = train_patches.epoch_order(config.seed, epoch)
            patches = order[(position * world + rank) * config.patches_per_batch :][
                : config.patches_per_batch
            ]
            columns = train_patches.step_feet(config.seed, epoch, step, len(patches), feet)
            try:
                loss = train_step(
                    net,
                    train_patches.batch(patches, columns, device),
                    optimizer,
                    weights,
                    config,
                    device,
                )
            except FloatingPointError as err:
                raise FloatingPointError(
                    f"{err} at step {step + 1} (epoch {epoch + 1}): training stopped; check the "
                    "dataset (python -m replicate.dataset --verify) and the learning rate"
                ) from None
            losses.append(float(loss))
            lr = optimizer.param_groups[0]["lr"]
            scheduler.step()
            bar.update()
            bar.set_postfix(loss=f"{losses[-1]:.3f}", lr=f"{lr:.2e}", refresh=False)
            elapsed = run.elapsed + time.perf_counter() - t0
            due = (step + 1) % config.validation_every == 0 or step + 1 == config.train_steps
            over = config.train_minutes > 0 and elapsed >= 60 * config.train_minutes
            if not (due or over):
                continue
            val_loss, val_acc, val_rmse = evaluate_loss(
                model, val_patches, validation, weights, config, device
            )
            if not (math.isfinite(val_loss) and math.isfinite(val_rmse)):
                raise FloatingPointError(f"non-finite validation loss at step {step + 1}")
            seconds = time.perf_counter() - t0
            t0 = time.perf_counter()
            run.history.append(
                {
                    "step": step + 1,
                    "epoch": (step + 1) / steps_per_epoch,
                    "train_loss": float(np.mean(losses)),
                    "val_loss": val_loss,
                    "val_accuracy": val_acc,
                    "val_rmse": val_rmse,
                    "lr": lr,
                    "seconds": seconds,
                }
            )
            losses = []
            improved = val_rmse < run.best["val_rmse"]
            if improved:
                run.best = {"step": step, "val_rmse": val_rmse, "val_loss": val_loss}
            run.reason = stop_reason(step, run.stale, run.elapsed, config)
            run.finished = run.reason is not None
            if world > 1:  # rank 0 decides (wall times differ between processes)
                flag = torch.tensor([float(run.finished)], device=device)
                torch.distributed.broadcast(flag, 0)
                run.finished = bool(flag.item())
            if rank == 0:
                payload = checkpoint_payload(base, model, optimizer, scheduler, step, run)
                if improved:
                    save_checkpoint(best_path, payload)
                save_checkpoint(last_path, payload)
                _write_history(out_dir / "history.csv", run.history)
            if progress:
                last = run.history[-1]
                bar.write(
                    f"step {step + 1}/{config.train_steps}: train {last['train_loss']:.4f}, "
                    f"val {val_loss:.4f}, val accuracy {val_acc:.3f}, val RMSE {val_rmse:.3f}, "
                    f"lr {lr:.2e}"
                )
            if run.reason == "time budget":
                warnings.warn(
                    f"training stopped by the {config.train_minutes}-minute safety net after "
                    f"{step + 1} of {config.train_steps} steps: the learning rate never annealed; "
                    "the result is not the profile's",
                    RuntimeWarning,
                    stacklevel=2,
                )
            if run.finished:
                break
            if stop_after_steps and step + 1 - since >= stop_after_steps:
                break
    finally:
        bar.close()
    finish_distributed(started)
    return _written(best_path)


def _written(path: Path) -> Path:
    if not path.is_file():
        raise RuntimeError(f"training ended without writing {path}")
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m replicate.train --profile P``: train on ``data/P/dataset`` into
    ``data/P/model`` (also under ``torchrun --nproc_per_node=N -m replicate.train``)."""

    parser = argparse.ArgumentParser(
        prog="python -m replicate.train", description=plain_text(main.__doc__)
    )
    parser.add_argument("--profile", default="default")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    config = TrainConfig.from_profile(args.profile)
    folder = data_dir(get_profile(args.profile).name)
    best = train(folder / "dataset", folder / "model", config, progress=not args.no_progress)
    if int(os.environ.get("RANK", "0")) == 0:
        print(f"best checkpoint: {best}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
