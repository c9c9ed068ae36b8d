"""How a run executes: loader workers, memory format, compilation, Adam, cuDNN, precision, DDP, signals.

None of these change what a run computes (beyond rounding), so ``--resume`` may change them. Each
"auto" choice is a pure function of the device type and the machine (measured in
``bench/results/train_speed.md``): on CUDA, workers on every usable core but one (at most
:data:`MAX_AUTO_WORKERS`), persistent, prefetching and pinned, channels-last, cuDNN autotuning
unless deterministic; on the CPU no workers (they would compete with the training threads) and
:data:`CPU_CHANNELS_LAST`; the fused Adam on both; ``torch.compile`` only when asked.
"""

from __future__ import annotations

import os
import shlex
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.distributed as dist
from torch import Tensor, nn

from kitbase.errors import check_choice
from kitbase.interrupts import forget_sigterm, take_sigterm
from kitbase.lifetime import follow_launcher

MEMORY_FORMATS = ("auto", "channels-last", "contiguous")
COMPILE_CHOICES = ("on", "off")
MAX_AUTO_WORKERS = 8
CUDA_PREFETCH = 4
# The CPU's defaults: bench/results/train_speed.md.
CPU_AUTO_WORKERS = 0
CPU_CHANNELS_LAST = True


def auto_workers(device_type: str, cpu_count: int | None, local_world_size: int = 1) -> int:
    """DataLoader workers per process for ``--workers auto``: ``cpu_count`` (None: 1) is the cores the
    job may use on this machine, shared by its ``local_world_size`` training processes."""
    if device_type != "cuda":
        return CPU_AUTO_WORKERS
    per_process = max(1, (cpu_count or 1) // max(1, local_world_size))
    return max(1, min(MAX_AUTO_WORKERS, per_process - 1))


def usable_cpus() -> int | None:
    """The cores this process may run on (affinity mask where the OS has one)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def ignore_stop_signals(worker_id: int) -> None:
    """A DataLoader worker ignores SIGINT and SIGTERM: the trainer, which also gets them, finishes its
    step and checkpoints, which needs its workers alive until the loader shuts them down."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def loader_options(workers: int, device_type: str) -> dict:
    """Keyword arguments for ``torch.utils.data.DataLoader`` with ``workers`` worker processes."""
    options: dict = {"num_workers": workers, "pin_memory": device_type == "cuda"}
    if workers > 0:
        options["persistent_workers"] = True
        options["prefetch_factor"] = CUDA_PREFETCH if device_type == "cuda" else 2
        options["worker_init_fn"] = ignore_stop_signals
    return options


def use_channels_last(requested: str, device_type: str) -> bool:
    check_choice("memory format", requested, MEMORY_FORMATS)
    return (device_type == "cuda" or CPU_CHANNELS_LAST) if requested == "auto" else requested == "channels-last"


def adam_options(device_type: str) -> dict:
    """Extra ``torch.optim.Adam`` arguments: the fused kernel (CUDA and CPU; other devices: none)."""
    return {"fused": True} if device_type in ("cuda", "cpu") else {}


@dataclass(frozen=True)
class BackendFlags:
    cudnn_benchmark: bool
    deterministic: bool


def backend_flags(device_type: str, deterministic: bool) -> BackendFlags:
    """cuDNN autotuning on CUDA unless deterministic algorithms are asked for."""
    return BackendFlags(cudnn_benchmark=device_type == "cuda" and not deterministic, deterministic=deterministic)


@contextmanager
def process_settings(flags: BackendFlags, threads: int | None = None) -> Iterator[None]:
    """Set the process-wide flags (and ``threads`` intra-op threads) for the run, restoring them after.

    Deterministic algorithms warn instead of failing for the few CUDA kernels without a
    deterministic version (the bilinear sampling's backward among them); CUBLAS_WORKSPACE_CONFIG
    is set if unset.
    """
    saved = (
        torch.backends.cudnn.benchmark,
        torch.backends.cudnn.deterministic,
        torch.are_deterministic_algorithms_enabled(),
        torch.is_deterministic_algorithms_warn_only_enabled(),
        torch.get_num_threads(),
    )
    torch.backends.cudnn.benchmark = flags.cudnn_benchmark
    if flags.deterministic:
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.backends.cudnn.deterministic = True
        torch.use_deterministic_algorithms(True, warn_only=True)
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.backends.cudnn.benchmark, torch.backends.cudnn.deterministic = saved[0], saved[1]
        torch.use_deterministic_algorithms(saved[2], warn_only=saved[3])
        torch.set_num_threads(saved[4])


# Several processes (GPUs or machines) with DistributedDataParallel.
@dataclass(frozen=True)
class DistContext:
    """This process's place in the job: global ``rank``, ``world_size`` processes, ``local_rank`` on
    this machine (selects the GPU). Rank 0 logs and checkpoints."""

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


def init_distributed(device: torch.device, ctx: DistContext, init_method: str = "env://") -> None:
    """Join the process group (NCCL on CUDA, gloo on the CPU) when there are several processes.
    ``init_method``: ``env://`` (MASTER_ADDR / MASTER_PORT, as torchrun sets them), ``file://`` or ``tcp://``."""
    follow_launcher()
    if ctx.is_distributed and not dist.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group(backend=backend, init_method=init_method, rank=ctx.rank, world_size=ctx.world_size)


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
    if ctx.is_distributed and dist.is_initialized():
        dist.barrier()


def shutdown(ctx: DistContext) -> None:
    if ctx.is_distributed and dist.is_initialized():
        dist.destroy_process_group()


# Numeric precision of the training step: which autocast dtype, and whether a gradient scaler.
PRECISIONS = ("auto", "bf16", "fp16", "fp32")


@dataclass(frozen=True)
class Precision:
    """A resolved precision: ``bf16``, ``fp16`` or ``fp32``, its autocast dtype (None: no autocast)
    and whether the loss is scaled (float16 only)."""

    name: str
    autocast_dtype: torch.dtype | None
    grad_scaler: bool


FP32 = Precision("fp32", None, False)
BF16 = Precision("bf16", torch.bfloat16, False)
FP16 = Precision("fp16", torch.float16, True)


def resolve_precision(requested: str, device_type: str, bf16_supported: bool) -> Precision:
    """The precision a run uses; ``bf16_supported`` (ignored on the CPU): the GPU computes bfloat16.
    ValueError: an unknown request, ``fp16`` on the CPU (no gradient scaling there), or ``bf16`` on a
    GPU without bfloat16."""
    check_choice("precision", requested, PRECISIONS)
    if device_type not in ("cuda", "cpu"):
        raise ValueError(f"precision: expected device type 'cuda' or 'cpu', got {device_type!r}")
    if requested == "auto":
        requested = "fp32" if device_type == "cpu" else "bf16" if bf16_supported else "fp16"
    if device_type == "cpu" and requested == "fp16":
        raise ValueError(
            "precision 'fp16' needs a CUDA device (float16 with gradient scaling); "
            "on the CPU use 'fp32' (default) or 'bf16'"
        )
    if device_type == "cuda" and requested == "bf16" and not bf16_supported:
        raise ValueError("precision 'bf16': this GPU does not support bfloat16; use 'fp16' or 'auto'")
    return {"fp32": FP32, "bf16": BF16, "fp16": FP16}[requested]


def device_precision(requested: str, device: torch.device) -> Precision:
    """:func:`resolve_precision` for an actual device (asks CUDA whether it supports bfloat16)."""
    return resolve_precision(requested, device.type, device.type == "cuda" and torch.cuda.is_bf16_supported())


def autocast(precision: Precision, device_type: str) -> AbstractContextManager:
    """The autocast context of the forward pass (a no-op for fp32)."""
    dtype = precision.autocast_dtype
    return nullcontext() if dtype is None else torch.autocast(device_type, dtype=dtype)


def make_scaler(precision: Precision, device_type: str) -> torch.amp.GradScaler | None:
    return torch.amp.GradScaler(device_type) if precision.grad_scaler else None


# Stopping a training run cleanly on Ctrl-C (SIGINT) or SIGTERM.
SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclass
class StopRequest:
    """Whether (and by which signal) the run was asked to stop; calling it is the loop's ``stop``."""

    signum: int | None = None

    def __call__(self) -> bool:
        return self.signum is not None


def resume_command(run_dir: Path) -> str:
    return f"semidepth train --resume {shlex.quote(str(run_dir))}"


class TrainingInterrupted(KeyboardInterrupt):
    """A run stopped by signal ``signum`` after writing its checkpoint at ``step`` of ``total_steps``."""

    def __init__(self, signum: int, step: int, total_steps: int, checkpoint: Path, run_dir: Path) -> None:
        self.signum, self.step, self.total_steps = int(signum), step, total_steps
        self.checkpoint, self.run_dir = Path(checkpoint), Path(run_dir)
        super().__init__(str(self))

    def __str__(self) -> str:
        return (
            f"interrupted ({signal.Signals(self.signum).name}) at step {self.step}/{self.total_steps}; checkpoint "
            f"{self.checkpoint} (step {self.step}); resume with: {resume_command(self.run_dir)}"
        )


@contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """Turn the first SIGINT/SIGTERM into a :class:`StopRequest`; a later SIGINT raises
    ``KeyboardInterrupt``, a later SIGTERM is ignored (main thread only; elsewhere signals keep their
    handlers and the request never fires)."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return

    def handler(signum, frame):
        if signum == signal.SIGTERM and not take_sigterm():
            return  # a repeat: the stop is under way
        if request.signum is not None:
            if signum == signal.SIGINT:  # Ctrl-C again: stop now
                raise KeyboardInterrupt()
            return  # SIGTERM after SIGINT: already stopping
        request.signum = signum
        again = "Ctrl-C again" if signum == signal.SIGINT else "SIGINT (Ctrl-C)"
        print(
            f"semidepth train: {signal.Signals(signum).name} received: stopping after this step with a checkpoint "
            f"({again} stops at once, keeping the last checkpoint)",
            file=sys.stderr,
            flush=True,
        )

    forget_sigterm()
    previous = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield request
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
