"""Data-parallel training through ``torch.distributed``: one process per rank, each with its own env.

Launched by ``torchrun --nproc-per-node N -m warpbiped.cli train ...``: torchrun sets ``RANK``, ``WORLD_SIZE``,
``LOCAL_RANK`` and the rendezvous address for every process; :func:`init_from_environment` joins the group
(NCCL on CUDA, gloo on the CPU). Every rank collects its own experience and computes gradients on its own
samples; :func:`average_gradients` all-reduces them (mean over ranks) before each optimiser step, so the
parameters, which start equal (:func:`broadcast_modules`), stay bit-identical on every rank. Without an
initialised process group every function here is the single-process identity.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable

import torch
import torch.distributed as dist
from torch import Tensor, nn

LAUNCH_VARIABLES = ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT")
"""Environment variables torchrun sets for each process it starts."""


def launched_by_torchrun() -> bool:
    """Whether this process was started by torchrun (or another launcher setting the same variables)."""
    return all(name in os.environ for name in LAUNCH_VARIABLES)


def init_from_environment(device: str | None) -> str:
    """Join the process group torchrun describes; return this rank's device (``cuda:LOCAL_RANK`` on CUDA).

    ``device`` is the requested device kind (``cpu``, ``cuda`` or ``cuda:K``; None: CUDA when present): on
    CUDA every rank takes the GPU of its local rank and the group uses NCCL, on the CPU gloo.
    """
    local_rank = int(os.environ["LOCAL_RANK"])
    cuda = torch.cuda.is_available() if device is None else device.startswith("cuda")
    if cuda:
        device = f"cuda:{local_rank}"
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if cuda else "gloo", device_id=torch.device(device) if cuda else None)
    return device if cuda else "cpu"


def rank() -> int:
    return dist.get_rank() if dist.is_initialized() else 0


def world_size() -> int:
    return dist.get_world_size() if dist.is_initialized() else 1


def is_main() -> bool:
    """Rank 0: the process that writes logs, checkpoints and config.json."""
    return rank() == 0


def all_reduce_sum(tensor: Tensor) -> Tensor:
    """Sum ``tensor`` over ranks in place (and return it)."""
    if world_size() > 1:
        dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
    return tensor


def all_reduce_max(tensor: Tensor) -> Tensor:
    """The elementwise maximum of ``tensor`` over ranks, in place (and return it)."""
    if world_size() > 1:
        dist.all_reduce(tensor, op=dist.ReduceOp.MAX)
    return tensor


def average_gradients(parameters: Iterable[nn.Parameter]) -> None:
    """Replace every gradient by its mean over ranks: one all-reduce of a flat buffer of all of them."""
    if world_size() == 1:
        return
    grads = [p.grad for p in parameters if p.grad is not None]
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat, op=dist.ReduceOp.SUM)
    flat /= world_size()
    offset = 0
    for g in grads:
        g.copy_(flat[offset : offset + g.numel()].view_as(g))
        offset += g.numel()


def broadcast_modules(*modules: nn.Module) -> None:
    """Copy rank 0's parameters and buffers into every rank's modules (identical initial networks)."""
    if world_size() == 1:
        return
    for module in modules:
        for tensor in [*module.parameters(), *module.buffers()]:
            dist.broadcast(tensor.data, src=0)


def on_main(compute: Callable[[], object]):
    """Run ``compute`` on rank 0 only and return its result on every rank; an exception it raises is raised
    on every rank (so that no rank waits forever for one that failed)."""
    if world_size() == 1:
        return compute()
    message = [None, None]
    if is_main():
        try:
            message[0] = compute()
        except Exception as error:  # re-raised below, on every rank
            message[1] = error
    dist.broadcast_object_list(message, src=0)
    if message[1] is not None:
        raise message[1]
    return message[0]


def barrier() -> None:
    if world_size() > 1:
        dist.barrier()
