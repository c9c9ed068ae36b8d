"""How a run executes on its device: loader workers, memory format, compilation, optimiser and cuDNN.

None of these change what a run computes (beyond floating-point rounding), so ``--resume``
may change them. Each "auto" choice is a pure function of the device type and the
machine; the measurements behind the defaults are in ``bench/results/train_speed.md``:

* workers: on CUDA the GPU must never wait for the main process to read the cache, so
  ``auto`` takes the cores this process may use (the machine's cores over the processes
  per machine) less one for the main process, at most :data:`MAX_AUTO_WORKERS`. On the
  CPU the workers would compete with the training threads for the same cores:
  ``auto`` is :data:`CPU_AUTO_WORKERS`.
* persistent workers (no restart at each epoch) and ``prefetch_factor``
  (:data:`CUDA_PREFETCH` batches per worker on CUDA) whenever there are workers; pinned
  host memory on CUDA, so that the copies to the device are asynchronous.
* memory format: channels-last on CUDA (tensor-core convolutions want NHWC) and, where
  :data:`CPU_CHANNELS_LAST` says so, on the CPU.
* ``torch.compile``: off unless asked (``--compile on``).
* Adam: the fused kernel (one launch for all parameters on CUDA; one pass over each
  parameter on the CPU).
* cuDNN autotuning (``torch.backends.cudnn.benchmark``) on CUDA unless the run asks for
  deterministic algorithms.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch
from torch import nn

MEMORY_FORMATS = ("auto", "channels-last", "contiguous")
COMPILE_CHOICES = ("on", "off")
MAX_AUTO_WORKERS = 8
CUDA_PREFETCH = 4
# The CPU's defaults: bench/results/train_speed.md.
CPU_AUTO_WORKERS = 0
CPU_CHANNELS_LAST = True


def auto_workers(device_type: str, cpu_count: int | None, local_world_size: int = 1) -> int:
    """DataLoader workers per process for ``--workers auto``.

    Args:
        device_type: ``"cuda"`` or ``"cpu"``.
        cpu_count: the cores this machine lets the job use (None: unknown, taken as 1).
        local_world_size: training processes on this machine (they share its cores).
    """
    if device_type != "cuda":
        return CPU_AUTO_WORKERS
    per_process = max(1, (cpu_count or 1) // max(1, local_world_size))
    return max(1, min(MAX_AUTO_WORKERS, per_process - 1))


def usable_cpus() -> int | None:
    """The cores this process may run on (affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count()


def ignore_stop_signals(worker_id: int) -> None:
    """A DataLoader worker's start: it ignores SIGINT and SIGTERM. A terminal's Ctrl-C (or a
    scheduler's SIGTERM to the job) reaches every process; the trainer finishes its step and
    checkpoints (:mod:`semidepth.train.interrupt`), which needs its workers alive until the
    loader shuts them down (they also exit when the trainer dies)."""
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
    """Whether the network and its input use the channels-last memory format."""
    if requested not in MEMORY_FORMATS:
        raise ValueError(f"memory format: expected one of {MEMORY_FORMATS}, got {requested!r}")
    if requested == "auto":
        return device_type == "cuda" or CPU_CHANNELS_LAST
    return requested == "channels-last"


def use_compile(requested: str, device_type: str) -> bool:
    """Whether to wrap the network in ``torch.compile``."""
    if requested not in COMPILE_CHOICES:
        raise ValueError(f"compile: expected one of {COMPILE_CHOICES}, got {requested!r}")
    return requested == "on"


def adam_options(device_type: str) -> dict:
    """Extra ``torch.optim.Adam`` arguments: the fused kernel (CUDA and CPU; other devices: none)."""
    return {"fused": True} if device_type in ("cuda", "cpu") else {}


@dataclass(frozen=True)
class BackendFlags:
    """cuDNN and determinism settings of a run (see :func:`backend_flags`)."""

    cudnn_benchmark: bool
    deterministic: bool


def backend_flags(device_type: str, deterministic: bool) -> BackendFlags:
    """cuDNN autotuning on CUDA unless deterministic algorithms are asked for."""
    return BackendFlags(cudnn_benchmark=device_type == "cuda" and not deterministic, deterministic=deterministic)


@contextmanager
def process_settings(flags: BackendFlags, threads: int | None = None) -> Iterator[None]:
    """Set the process-wide flags for the run, and restore the previous ones afterwards.

    cuDNN autotuning as ``flags`` says; deterministic algorithms where asked (they warn
    instead of failing for the few CUDA kernels without a deterministic version, the
    bilinear sampling's backward among them, so such a run is deterministic except for
    those; CUBLAS_WORKSPACE_CONFIG is set if unset); ``threads`` intra-op threads.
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


def prepare_model(model: nn.Module, channels_last: bool) -> nn.Module:
    """The model in its memory format (in place; returned for chaining)."""
    if channels_last:
        model.to(memory_format=torch.channels_last)
    return model


def compiled(model: nn.Module, enabled: bool) -> nn.Module:
    """``torch.compile(model)`` when ``enabled`` (static shapes: every training batch has one size)."""
    return torch.compile(model, dynamic=False) if enabled else model
