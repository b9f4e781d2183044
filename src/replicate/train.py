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
import io
import math
import os
import pickle
import sys
import time
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from replicate.model import FootholdNet
from replicate.profiles import Profile, get_profile
from replicate.rebalance import ClassTable
from replicate.shards import Dataset
from replicate.storage import atomic_write, atomic_write_bytes, package_versions, read_json

CHECKPOINT_FORMAT = "replicate.FootholdNet/2"  # 2: cost_weights (eq. 9 weights, margin)
HISTORY_FIELDS = ("epoch", "train_loss", "val_loss", "val_accuracy", "lr", "seconds")


class CheckpointError(ValueError):
    """A checkpoint file is truncated, foreign or of another format."""


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (units in comments); built from a profile."""

    seed: int = 0
    epochs: int = 4
    batch_size: int = 32
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    lr_schedule: str = "cosine"  # or "constant"
    patience: int = 5  # [epochs] early stopping on the validation loss
    minutes: float = 22.0  # [min] wall-time budget, 0 = none
    rows_per_epoch: int = 0  # 0 = the whole training split
    ordinal: bool = True
    dropout: float = 0.3

    @classmethod
    def from_profile(cls, profile: str | Profile) -> TrainConfig:
        p = get_profile(profile) if isinstance(profile, str) else profile
        return cls(
            seed=p.seed,
            epochs=p.train_epochs,
            batch_size=p.batch_size,
            learning_rate=p.learning_rate,
            weight_decay=p.weight_decay,
            lr_schedule=p.lr_schedule,
            patience=p.early_stopping_patience,
            minutes=p.train_minutes,
            rows_per_epoch=p.train_rows_per_epoch,
            ordinal=p.ordinal_loss,
        )

    def __post_init__(self) -> None:
        if self.lr_schedule not in ("cosine", "constant"):
            raise ValueError(
                f"lr_schedule must be 'cosine' or 'constant', got {self.lr_schedule!r}"
            )
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError("epochs and batch_size must be >= 1")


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


# ----------------------------------------------------------------------------- checkpoints
def _plain(value: Any) -> Any:
    """NumPy scalars to Python numbers, recursively (``weights_only`` loading accepts no NumPy)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_plain(v) for v in value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def save_checkpoint(path: Path, payload: dict[str, Any]) -> Path:
    """Write a checkpoint atomically (plain tensors and Python values only)."""
    buffer = io.BytesIO()
    torch.save(_plain(payload), buffer)
    return atomic_write_bytes(path, buffer.getvalue())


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
        raise CheckpointError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint")
    return payload


def model_from_checkpoint(payload: dict[str, Any]) -> FootholdNet:
    """The network of a checkpoint, in eval mode."""
    model = FootholdNet(**payload["model_config"])
    model.load_state_dict(payload["model_state"])
    return model.eval()


def _scheduler(optimizer: torch.optim.Optimizer, config: TrainConfig):
    if config.lr_schedule == "cosine":
        return torch.optim.lr_scheduler.LambdaLR(
            optimizer,
            lambda e: 0.5 * (1 + math.cos(math.pi * min(e, config.epochs) / config.epochs)),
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
    data = Dataset(dataset_dir)
    classes = read_json(dataset_dir / "classes.json")
    if classes.get("dataset_config_key") != data.metadata["config_key"]:
        raise ValueError(
            f"{dataset_dir}/classes.json belongs to another dataset: rerun notebook 03"
        )
    table = ClassTable.from_dict(classes)
    weights = torch.tensor(classes["weights"], dtype=torch.float32, device=device)
    train_rows, val_rows = Batches(data, "train", table), Batches(data, "val", table)
    if not len(train_rows) or not len(val_rows):
        raise ValueError(f"{dataset_dir} has an empty train or validation split")

    torch.manual_seed(config.seed)
    model = FootholdNet(num_classes=table.n_classes, dropout=config.dropout).to(device)
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    scheduler = _scheduler(optimizer, config)
    history: list[dict[str, float]] = []
    best = {"epoch": -1, "val_loss": math.inf}
    start_epoch = 0
    last_path, best_path = out_dir / "last.pt", out_dir / "best.pt"
    identity = {"dataset_key": data.metadata["config_key"], "train_config": asdict(config)}
    if resume and last_path.exists():
        state = load_checkpoint(last_path, device)
        if {k: state.get(k) for k in identity} != identity:
            raise ValueError(f"{last_path} is from another dataset or config; delete it to restart")
        model.load_state_dict(state["model_state"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        torch.set_rng_state(state["rng"])
        history, best, start_epoch = state["history"], state["best"], state["epoch"] + 1
        if state.get("finished"):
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
        "class_weights": classes["weights"],
        "normalisers": data.metadata["normalisers"],
        "cost_range": data.metadata["cost_range"],
        "cost_weights": {
            key: data.metadata["config"][key] for key in ("alpha_k", "alpha_e", "margin_scale")
        },
        "versions": package_versions(),
        **identity,
    }
    elapsed = sum(h["seconds"] for h in history)
    stale = start_epoch - 1 - best["epoch"]
    finished = False
    epoch = start_epoch
    for epoch in range(start_epoch, config.epochs):
        t0 = time.perf_counter()
        model.train()
        order = train_rows.order(config.seed, epoch, config.rows_per_epoch)
        if world > 1:  # every rank the same number of steps, on disjoint rows
            order = order[rank : len(order) // world * world : world]
        steps = range(0, len(order), config.batch_size)
        bar = tqdm(
            steps, desc=f"epoch {epoch + 1}/{config.epochs}", disable=not progress, leave=False
        )
        total = 0.0
        for start in bar:
            x, f, y = train_rows.batch(order[start : start + config.batch_size], device)
            optimizer.zero_grad(set_to_none=True)
            loss = weighted_loss(net(x, f), y, weights, config.ordinal)
            loss.backward()
            optimizer.step()
            total += float(loss.detach()) * len(x)
            bar.set_postfix(loss=f"{float(loss.detach()):.3f}")
        lr = optimizer.param_groups[0]["lr"]
        scheduler.step()
        val_loss, val_acc = evaluate_loss(model, val_rows, weights, config.ordinal, device)
        seconds = time.perf_counter() - t0
        elapsed += seconds
        history.append(
            {
                "epoch": epoch + 1,
                "train_loss": total / len(order),
                "val_loss": val_loss,
                "val_accuracy": val_acc,
                "lr": lr,
                "seconds": seconds,
            }
        )
        improved = val_loss < best["val_loss"]
        if improved:
            best = {"epoch": epoch, "val_loss": val_loss}
            stale = 0
        else:
            stale += 1
        out_of_time = config.minutes > 0 and elapsed >= 60 * config.minutes
        finished = epoch + 1 == config.epochs or stale >= config.patience or out_of_time
        if world > 1:  # rank 0 decides (wall times differ between processes)
            flag = torch.tensor([float(finished)], device=device)
            torch.distributed.broadcast(flag, 0)
            finished = bool(flag.item())
        payload = {
            **base,
            "model_state": model.state_dict(),
            "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict(),
            "rng": torch.get_rng_state(),
            "epoch": epoch,
            "history": history,
            "best": best,
            "finished": finished,
        }
        if rank == 0:
            if improved:
                save_checkpoint(best_path, payload)
            save_checkpoint(last_path, payload)
            _write_history(out_dir / "history.csv", history)
        if progress:
            print(
                f"epoch {epoch + 1}: train {history[-1]['train_loss']:.4f}, val {val_loss:.4f}, "
                f"val accuracy {val_acc:.3f}, {seconds:.0f} s"
            )
        if finished or (stop_after_epochs and epoch + 1 - start_epoch >= stop_after_epochs):
            break
    _finish(started)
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
