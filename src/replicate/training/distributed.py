"""Training on several GPUs under ``torchrun`` (``WORLD_SIZE`` > 1): the process group, the
grouped forward as a module DistributedDataParallel can wrap, and the end of the run."""

from __future__ import annotations

import os

import torch

from replicate.model import FootholdNet

__all__ = ["GroupedForward", "finish_distributed", "grouped_forward", "start_distributed"]


class GroupedForward(torch.nn.Module):
    """The network's grouped forward as a module's ``forward``, for DistributedDataParallel."""

    def __init__(self, model: FootholdNet) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
        return self.model.forward_grouped(x, f)


def start_distributed(device) -> tuple[int, int, bool]:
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


def finish_distributed(started: bool) -> None:
    """Wait for every process, then end the process group if this run started it."""
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.barrier()
        if started:
            torch.distributed.destroy_process_group()


def grouped_forward(net: torch.nn.Module):
    """``forward_grouped`` of a model or of the model inside DistributedDataParallel (which
    only synchronises gradients through its own ``forward``)."""
    if isinstance(net, torch.nn.parallel.DistributedDataParallel):
        return net  # wraps a GroupedForward
    return net.forward_grouped
