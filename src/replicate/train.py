"""Training the foothold network (paper Sec. IV-C, eq. 11, Table II).

Loss: the weighted cross-entropy of eq. 11, each pixel weighted by its true class's weight (eq. 12,
from the rebalancing) times, as in the authors' code, the ordinal factor ``|argmax - label| + 1``
(an option, on by default), normalised by the sum of the weights.

Optimiser: AdamW with Table II's weight decay. The ``paper`` profile uses Table II as is (lr 5e-4,
batch 8, up to 400 epochs, constant rate, early stopping on the validation loss). The ``default``
profile is CPU-sized: batch 32 (163 vs 86 samples/s on this 2-core CPU), lr 1e-3 with a cosine decay
over at most 14 epochs, and a 22-minute budget, so that it trains in about 25 minutes.

Determinism: the model is initialised from the seed; each epoch's order is a permutation drawn
from ``(seed, epoch)``; dropout draws from torch's global generator, whose state is saved with every
checkpoint. ``train(..., resume=True)`` therefore continues an interrupted run to the same weights
as an uninterrupted one.

Checkpoints ``best.pt`` (lowest validation loss) and ``last.pt`` hold plain tensors and Python
values only, are written atomically and are read with ``torch.load(weights_only=True)``.

Several GPUs: launched by ``torchrun`` (``WORLD_SIZE`` > 1), :func:`train` runs PyTorch's
distributed data parallel: each process takes every ``WORLD_SIZE``-th row of the epoch's order
(so one step sees ``batch_size x WORLD_SIZE`` samples; the learning rate is not rescaled),
gradients are averaged, rank 0 writes the checkpoints and the history, and rank 0's stopping
decision is broadcast. ``python -m replicate.train --profile paper`` is the entry point.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from replicate.checkpoint import CHECKPOINT_FORMAT, load_checkpoint, save_checkpoint
from replicate.model import FootholdNet
from replicate.profiles import Profile, get_profile
from replicate.rebalance import ClassTable, read_classes
from replicate.shards import Dataset
from replicate.storage import atomic_write, package_versions

HISTORY_FIELDS = ("epoch", "train_loss", "val_loss", "val_accuracy", "lr", "seconds")


@dataclass(frozen=True)
class TrainConfig:
    """Training settings, named as the :class:`~replicate.profiles.Profile`'s fields (units and
    reasons there); built from a profile by :meth:`from_profile`."""

    seed: int = 0
    train_epochs: int = 4
    batch_size: int = 32
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    lr_schedule: str = "cosine"  # or "constant"
    early_stopping_patience: int = 5  # [epochs] on the validation loss
    train_minutes: float = 22.0  # [min] wall-time budget, 0 = none
    train_rows_per_epoch: int = 0  # 0 = the whole training split
    ordinal_loss: bool = True
    dropout: float = 0.3

    @classmethod
    def from_profile(cls, profile: str | Profile) -> TrainConfig:
        p = get_profile(profile) if isinstance(profile, str) else profile
        return cls(**{f.name: getattr(p, f.name) for f in fields(cls)})

    def __post_init__(self) -> None:
        if self.lr_schedule not in ("cosine", "constant"):
            raise ValueError(
                f"lr_schedule must be 'cosine' or 'constant', got {self.lr_schedule!r}"
            )
        if self.train_epochs < 1 or self.batch_size < 1:
            raise ValueError("train_epochs and batch_size must be >= 1")


def default_device() -> torch.device:
    """CUDA when available, else the CPU."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


# ----------------------------------------------------------------------------- loss
def weighted_loss(
    logits: torch.Tensor, target: torch.Tensor, weights: torch.Tensor, ordinal: bool = True
) -> torch.Tensor:
    """Eq. 11: ``-sum_i w_i log p_i(y_i) / sum_i w_i`` over pixels, ``w_i = w_{y_i}`` (eq. 12),
    times ``|argmax_i - y_i| + 1`` when ``ordinal``.

    ``logits`` (B, C, H, W), ``target`` (B, H, W) class indices, ``weights`` (C,).
    """
    weighted, total = _loss_terms(logits, target, weights, ordinal)
    return weighted / total


def _loss_terms(
    logits: torch.Tensor, target: torch.Tensor, weights: torch.Tensor, ordinal: bool
) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. 11's numerator ``sum_i w_i (-log p_i(y_i))`` and denominator ``sum_i w_i``."""
    log_p = F.log_softmax(logits, dim=1)
    nll = -log_p.gather(1, target[:, None]).squeeze(1)  # (B, H, W)
    w = weights[target]
    if ordinal:
        w = w * ((logits.argmax(dim=1) - target).abs() + 1).to(w.dtype)
    return (w * nll).sum(), w.sum()


# ----------------------------------------------------------------------------- data
class Batches:
    """Rows of one split, gathered from the dataset's memory maps batch by batch."""

    def __init__(self, data: Dataset, split: str, table: ClassTable) -> None:
        self.data = data
        self.rows = data.rows(split)
        self.lookup = torch.from_numpy(table.lookup.astype(np.int64))

    def __len__(self) -> int:
        return len(self.rows)

    def batch(self, rows: np.ndarray, device: torch.device) -> tuple[torch.Tensor, ...]:
        """``(elevation (B, 1, 40, 40), foot (B, 2), classes (B, 40, 40))`` on ``device``."""
        inputs, feet, labels = self.data.gather(rows)
        x = torch.from_numpy(inputs.astype(np.float32))[:, None]
        f = torch.from_numpy(feet)
        y = self.lookup[torch.from_numpy(labels.astype(np.int64))]
        return x.to(device), f.to(device), y.to(device)

    def order(self, seed: int, epoch: int, count: int = 0) -> np.ndarray:
        """Rows of an epoch: a permutation drawn from ``(seed, epoch)``, the first ``count``."""
        perm = np.random.default_rng([seed, 5, epoch]).permutation(len(self.rows))
        return self.rows[perm[:count] if count else perm]


def evaluate_loss(
    model: FootholdNet,
    batches: Batches,
    weights: torch.Tensor,
    ordinal: bool,
    device: torch.device,
    batch_size: int = 64,
) -> tuple[float, float]:
    """Validation loss (eq. 11, pixel-weighted over the split) and pixel accuracy."""
    model.eval()
    num = den = correct = total = 0.0
    with torch.inference_mode():
        for start in range(0, len(batches), batch_size):
            x, f, y = batches.batch(batches.rows[start : start + batch_size], device)
            logits = model(x, f)
            weighted, total_w = _loss_terms(logits, y, weights, ordinal)
            num += float(weighted)
            den += float(total_w)
            correct += float((logits.argmax(dim=1) == y).sum())
            total += y.numel()
    return num / max(den, 1e-12), correct / max(total, 1)


def _scheduler(optimizer: torch.optim.Optimizer, config: TrainConfig):
    n = config.train_epochs
    if config.lr_schedule == "cosine":
        return torch.optim.lr_scheduler.LambdaLR(
            optimizer,
            lambda e: 0.5 * (1 + math.cos(math.pi * min(e, n) / n)),
        )
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda e: 1.0)


def _write_history(path: Path, history: list[dict[str, float]]) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=HISTORY_FIELDS)
            writer.writeheader()
            writer.writerows(history)

    atomic_write(path, write)


# ----------------------------------------------------------------------------- training
def stop_reason(epoch: int, stale: int, elapsed_s: float, config: TrainConfig) -> str | None:
    """Why training ends after (0-based) ``epoch``, or ``None`` to go on: the epoch budget
    (``"epochs"``), ``early_stopping_patience`` epochs without a better validation loss
    (``"early stopping"``), or the wall-time budget (``"time budget"``, when
    ``train_minutes`` > 0)."""
    if epoch + 1 >= config.train_epochs:
        return "epochs"
    if stale >= config.early_stopping_patience:
        return "early stopping"
    if config.train_minutes > 0 and elapsed_s >= 60 * config.train_minutes:
        return "time budget"
    return None


@dataclass
class _Run:
    """The mutable state of a training run (what ``last.pt`` saves besides the weights)."""

    history: list[dict[str, float]]
    best: dict[str, float]  # {"epoch": 0-based epoch of the best validation loss, "val_loss"}
    start_epoch: int = 0
    finished: bool = False

    @property
    def elapsed(self) -> float:
        return sum(h["seconds"] for h in self.history)

    @property
    def stale(self) -> int:
        """Epochs since the best validation loss."""
        return len(self.history) - 1 - self.best["epoch"] if self.history else 0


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
    return _Run(state["history"], state["best"], state["epoch"] + 1, bool(state.get("finished")))


def train_epoch(
    net: torch.nn.Module,
    batches: Batches,
    order: np.ndarray,
    optimizer: torch.optim.Optimizer,
    weights: torch.Tensor,
    config: TrainConfig,
    device: torch.device,
    bar=None,
    epoch: int = 0,
) -> float:
    """One pass over the rows ``order`` in batches of ``config.batch_size``: eq. 11's loss,
    AdamW steps. Returns the mean training loss per sample; a non-finite loss raises
    ``FloatingPointError`` naming the (1-based) epoch and step."""
    net.train()
    total = 0.0
    for step, start in enumerate(range(0, len(order), config.batch_size)):
        x, f, y = batches.batch(order[start : start + config.batch_size], device)
        optimizer.zero_grad(set_to_none=True)
        loss = weighted_loss(net(x, f), y, weights, config.ordinal_loss)
        if not torch.isfinite(loss):
            raise FloatingPointError(
                f"non-finite training loss ({float(loss.detach())}) at epoch {epoch + 1}, "
                f"step {step + 1}: "
                "training stopped; check the dataset (python -m replicate.dataset --verify) and "
                "the learning rate"
            )
        loss.backward()
        optimizer.step()
        total += float(loss.detach()) * len(x)
        if bar is not None:
            bar.update()
            bar.set_postfix(loss=f"{float(loss.detach()):.3f}")
    return total / len(order)


def _epoch_order(batches: Batches, config: TrainConfig, epoch: int, rank: int, world: int):
    order = batches.order(config.seed, epoch, config.train_rows_per_epoch)
    if world > 1:  # every rank the same number of steps, on disjoint rows
        order = order[rank : len(order) // world * world : world]
    return order


def checkpoint_payload(
    base: dict[str, Any],
    model: FootholdNet,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    epoch: int,
    run: _Run,
) -> dict[str, Any]:
    """What ``best.pt`` and ``last.pt`` hold after ``epoch``: ``base`` (format, model config,
    class table, label spec, versions, identity) plus the weights and the training state."""
    return {
        **base,
        "model_state": model.state_dict(),
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict(),
        "rng": torch.get_rng_state(),
        "epoch": epoch,
        "history": run.history,
        "best": run.best,
        "finished": run.finished,
    }


def train(
    dataset_dir: str | Path,
    out_dir: str | Path,
    config: TrainConfig,
    resume: bool = True,
    device: torch.device | str | None = None,
    progress: bool = True,
    stop_after_epochs: int | None = None,
) -> Path:
    """Train on ``dataset_dir`` into ``out_dir`` (``best.pt``, ``last.pt``, ``history.csv``).

    With ``resume`` and a ``last.pt`` of the same dataset and config, training continues where it
    stopped. ``stop_after_epochs`` ends this call early (to test resuming). Returns ``best.pt``.
    """
    from tqdm.auto import tqdm

    world, rank, started = _distributed(device)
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
    weights = torch.tensor(class_weights, dtype=torch.float32, device=device)
    train_rows, val_rows = Batches(data, "train", table), Batches(data, "val", table)
    if not len(train_rows) or not len(val_rows):
        raise ValueError(f"{dataset_dir} has an empty train or validation split")

    torch.manual_seed(config.seed)
    model = FootholdNet(num_classes=table.n_classes, dropout=config.dropout).to(device)
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    scheduler = _scheduler(optimizer, config)
    last_path, best_path = out_dir / "last.pt", out_dir / "best.pt"
    identity = {"dataset_key": data.metadata["config_key"], "train_config": asdict(config)}
    run = _Run([], {"epoch": -1, "val_loss": math.inf})
    if resume and last_path.exists():
        run = _resume(last_path, identity, model, optimizer, scheduler, device)
        if run.finished:
            _finish(started)
            return best_path
    net = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None
        )
    base = {
        "format": CHECKPOINT_FORMAT,
        "model_config": model.config_dict(),
        "class_table": table.as_dict(),
        "class_weights": class_weights.tolist(),
        "label_spec": data.label_spec.as_dict(),
        "height_range": list(height_range),  # [m] hip-relative heights of the training inputs
        "versions": package_versions(),
        **identity,
    }
    for epoch in range(run.start_epoch, config.train_epochs):
        t0 = time.perf_counter()
        order = _epoch_order(train_rows, config, epoch, rank, world)
        bar = tqdm(
            total=-(-len(order) // config.batch_size),
            desc=f"epoch {epoch + 1}/{config.train_epochs}",
            disable=not progress,
            leave=False,
        )
        train_loss = train_epoch(
            net, train_rows, order, optimizer, weights, config, device, bar, epoch
        )
        bar.close()
        lr = optimizer.param_groups[0]["lr"]
        scheduler.step()
        val_loss, val_acc = evaluate_loss(model, val_rows, weights, config.ordinal_loss, device)
        if not math.isfinite(val_loss):
            raise FloatingPointError(f"non-finite validation loss after epoch {epoch + 1}")
        seconds = time.perf_counter() - t0
        run.history.append(
            {
                "epoch": epoch + 1,
                "train_loss": train_loss,
                "val_loss": val_loss,
                "val_accuracy": val_acc,
                "lr": lr,
                "seconds": seconds,
            }
        )
        improved = val_loss < run.best["val_loss"]
        if improved:
            run.best = {"epoch": epoch, "val_loss": val_loss}
        run.finished = stop_reason(epoch, run.stale, run.elapsed, config) is not None
        if world > 1:  # rank 0 decides (wall times differ between processes)
            flag = torch.tensor([float(run.finished)], device=device)
            torch.distributed.broadcast(flag, 0)
            run.finished = bool(flag.item())
        if rank == 0:
            payload = checkpoint_payload(base, model, optimizer, scheduler, epoch, run)
            if improved:
                save_checkpoint(best_path, payload)
            save_checkpoint(last_path, payload)
            _write_history(out_dir / "history.csv", run.history)
        if progress:
            print(
                f"epoch {epoch + 1}: train {train_loss:.4f}, val {val_loss:.4f}, "
                f"val accuracy {val_acc:.3f}, {seconds:.0f} s"
            )
        if run.finished or (stop_after_epochs and epoch + 1 - run.start_epoch >= stop_after_epochs):
            break
    _finish(started)
    if not best_path.is_file():
        raise RuntimeError(f"training ended without writing {best_path}")
    return best_path


def _distributed(device) -> tuple[int, int, bool]:
    """``(world size, rank, whether this call started the process group)`` under torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 1, 0, False
    dist = torch.distributed
    if dist.is_initialized():
        return world, dist.get_rank(), False
    cuda = torch.cuda.is_available() and (device is None or torch.device(device).type == "cuda")
    dist.init_process_group("nccl" if cuda else "gloo")
    return world, dist.get_rank(), True


def _finish(started: bool) -> None:
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.barrier()
        if started:
            torch.distributed.destroy_process_group()


def main(argv: list[str] | None = None) -> int:
    """``python -m replicate.train --profile P``: train on ``data/P/dataset`` into
    ``data/P/model`` (also under ``torchrun --nproc_per_node=N -m replicate.train``)."""
    from replicate.paths import data_dir

    parser = argparse.ArgumentParser(prog="python -m replicate.train", description=main.__doc__)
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
