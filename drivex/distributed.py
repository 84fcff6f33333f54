"""Training on several processes with torch.distributed, started by ``torchrun``.

    torchrun --nproc-per-node 2 -m drivex train --config train/td3_lite.yaml --data bench --out runs/td3

torchrun sets ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK`` and the rendezvous; :func:`setup` joins the process
group (NCCL on GPUs, gloo on CPU). Without torchrun everything here is a no-op and training runs as
one process, exactly as before.

What is distributed (data parallel, as DistributedDataParallel does it):
- the training clips are sharded by rank (:meth:`DistContext.shard`, DistributedSampler's padding),
  so each process fills its own bottom-up cache and replay with its own clips;
- every optimiser step averages the gradients over the processes first (:func:`average_gradients`,
  one flattened all-reduce per step). The learner updates are not wrapped in DDP itself: each update
  runs several backward passes that reach different parameter subsets (critic, each policy head,
  the auto-encoder) through sub-modules, which DDP's one-forward-one-backward reducer does not
  support; the all-reduce before each ``step()`` is the same arithmetic. G's supervised training
  (`drivex train-saliency`) is a plain model and uses DDP directly.
- all processes start from rank 0's weights and, fed the same averaged gradients, stay bit-identical.
"""

from __future__ import annotations

import datetime
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import torch
import torch.distributed as dist
from torch import nn

T = TypeVar("T")


def is_distributed() -> bool:
    """True inside an initialised process group of more than one process."""
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def launched_by_torchrun() -> bool:
    return int(os.environ.get("WORLD_SIZE", "1")) > 1


def env_rank() -> int:
    """This process's rank from torchrun's environment (0 outside torchrun), before any setup."""
    return int(os.environ.get("RANK", "0"))


@dataclass(frozen=True)
class DistContext:
    """Rank, world size and the device of this process."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: str = "cpu"

    @property
    def is_main(self) -> bool:
        """Rank 0 writes checkpoints, logs, train.rrd and validates."""
        return self.rank == 0

    def shard(self, items: Sequence[T]) -> list[T]:
        """This rank's share: ``items[rank::world]`` after padding with the first items to a multiple of
        the world size (as DistributedSampler), so every rank runs the same number of batches."""
        items = list(items)
        if self.world_size == 1 or not items:
            return items
        total = -(-len(items) // self.world_size) * self.world_size
        padded = items + [items[i % len(items)] for i in range(total - len(items))]
        return padded[self.rank::self.world_size]

    def all_true(self, flag: bool) -> bool:
        """Whether ``flag`` holds on every rank (one tiny all-reduce)."""
        if self.world_size == 1:
            return flag
        t = torch.tensor([0 if flag else 1], dtype=torch.int64, device=self._comm_device)
        dist.all_reduce(t)
        return int(t.item()) == 0

    def barrier(self) -> None:
        if self.world_size > 1:
            dist.barrier()

    def gather(self, obj: Any) -> list[Any]:
        """Every rank's ``obj`` (picklable), in rank order, on every rank."""
        if self.world_size == 1:
            return [obj]
        out: list[Any] = [None] * self.world_size
        dist.all_gather_object(out, obj)
        return out

    def broadcast_modules(self, modules: Iterable[nn.Module]) -> None:
        """Copy rank 0's parameters and buffers into every rank's modules."""
        if self.world_size == 1:
            return
        with torch.no_grad():
            for module in modules:
                for t in list(module.parameters()) + list(module.buffers()):
                    dist.broadcast(t.data, src=0)

    @property
    def _comm_device(self) -> str:
        return self.device if dist.get_backend() == "nccl" else "cpu"


def setup(device: str = "cpu") -> DistContext:
    """Join torchrun's process group (once per process) and return this rank's context.

    The backend is NCCL when training on CUDA, gloo otherwise. On CUDA each process takes the GPU
    ``cuda:LOCAL_RANK`` of its node. Outside torchrun: rank 0 of 1, nothing initialised.
    """
    if not launched_by_torchrun():
        return DistContext(device=device)
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    cuda = device.startswith("cuda") and torch.cuda.is_available()
    if cuda:
        device = f"cuda:{local_rank}"
        torch.cuda.set_device(local_rank)
    if not dist.is_initialized():
        # Long timeout: the other ranks wait while rank 0 pretrains G or validates.
        dist.init_process_group(backend="nccl" if cuda else "gloo", timeout=datetime.timedelta(hours=4))
    return DistContext(dist.get_rank(), dist.get_world_size(), local_rank, device)


def teardown() -> None:
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def average_gradients(optimiser: torch.optim.Optimizer) -> None:
    """Average the gradients of ``optimiser``'s parameters over all processes (no-op in one process).

    One all-reduce of the flattened gradients per step (a single bucket: the agent's networks are small).
    """
    if not is_distributed():
        return
    grads = [p.grad for group in optimiser.param_groups for p in group["params"] if p.grad is not None]
    if not grads:
        return
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= dist.get_world_size()
    offset = 0
    for g in grads:
        n = g.numel()
        g.copy_(flat[offset:offset + n].view_as(g))
        offset += n


def parameter_checksum(modules: Iterable[nn.Module]) -> float:
    """A float64 sum over all parameters (equal on every rank when the replicas agree bit for bit)."""
    total = torch.zeros((), dtype=torch.float64)
    for module in modules:
        for p in module.parameters():
            total += p.detach().double().sum().cpu() + p.detach().double().abs().sum().cpu() * 1e-3
    return float(total)
