"""Several processes (GPUs or machines) with DistributedDataParallel.

``torchrun --nproc-per-node N -m semidepth.cli train ...`` starts N processes with
``RANK``, ``WORLD_SIZE`` and ``LOCAL_RANK`` set; :func:`init_distributed` joins them
into one process group (NCCL on CUDA, gloo on the CPU). Each process takes its slice of
every global batch (:class:`semidepth.train.sampler.ResumableSampler`), DDP averages the
gradients, so every process keeps identical weights; only rank 0 writes logs and
checkpoints. Without those variables (or with ``WORLD_SIZE=1``) nothing is initialised and
the helpers are no-ops.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import Tensor, nn

from kitbase.lifetime import follow_launcher


@dataclass(frozen=True)
class DistContext:
    """This process's place in the job.

    Attributes:
        rank: global rank (0 .. world_size - 1).
        world_size: number of processes.
        local_rank: rank on this machine (selects the GPU).
    """

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    def __post_init__(self) -> None:
        if self.world_size < 1 or not 0 <= self.rank < self.world_size or self.local_rank < 0:
            raise ValueError(
                f"DistContext: bad rank {self.rank} / world_size {self.world_size} / local_rank {self.local_rank}"
            )

    @property
    def is_main(self) -> bool:
        """True on rank 0 (the process that logs and checkpoints)."""
        return self.rank == 0

    @property
    def is_distributed(self) -> bool:
        return self.world_size > 1


SINGLE = DistContext()


def context_from_env() -> DistContext:
    """Read ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK`` (as torchrun sets them); absent: one process."""
    try:
        world = int(os.environ.get("WORLD_SIZE", "1"))
        rank = int(os.environ.get("RANK", "0"))
        local = int(os.environ.get("LOCAL_RANK", str(rank)))
    except ValueError as exc:
        raise ValueError(f"RANK / WORLD_SIZE / LOCAL_RANK: expected integers ({exc})") from None
    return DistContext(rank=rank, world_size=world, local_rank=local)


def init_distributed(device: torch.device, ctx: DistContext | None = None, init_method: str = "env://") -> DistContext:
    """Join the process group when there are several processes.

    Args:
        device: this process's device (NCCL for CUDA, gloo for the CPU).
        ctx: the place in the job (default: from the environment).
        init_method: rendezvous (``env://`` uses MASTER_ADDR / MASTER_PORT, as torchrun
            sets them; ``file:///path`` or ``tcp://host:port`` work too).

    Returns:
        The context.
    """
    ctx = context_from_env() if ctx is None else ctx
    follow_launcher()
    if ctx.is_distributed and not dist.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group(backend=backend, init_method=init_method, rank=ctx.rank, world_size=ctx.world_size)
    return ctx


def wrap_model(model: nn.Module, ctx: DistContext, device: torch.device) -> nn.Module:
    """DistributedDataParallel around ``model`` when there are several processes (it then
    broadcasts rank 0's weights to all); the model itself otherwise."""
    if not ctx.is_distributed:
        return model
    ids = [device.index] if device.type == "cuda" else None
    # Gradients as views into the all-reduce buckets: one copy less per step.
    return nn.parallel.DistributedDataParallel(model, device_ids=ids, gradient_as_bucket_view=True)


def mean_over_processes(values: Tensor, ctx: DistContext) -> Tensor:
    """The element-wise mean of ``values`` over all processes (a NaN anywhere reaches all)."""
    if not ctx.is_distributed:
        return values
    values = values.clone()
    dist.all_reduce(values, op=dist.ReduceOp.SUM)
    return values / ctx.world_size


def barrier(ctx: DistContext) -> None:
    """Wait for every process (no-op for one)."""
    if ctx.is_distributed and dist.is_initialized():
        dist.barrier()


def shutdown(ctx: DistContext) -> None:
    """Leave the process group, if one was joined."""
    if ctx.is_distributed and dist.is_initialized():
        dist.destroy_process_group()
