"""Which torch device a command runs on: ``--device auto|cpu|cuda``, one rule for train, evaluate and predict."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # torch is imported where a device is resolved, not by the commands' parsers
    import torch

DEVICES = ("auto", "cpu", "cuda")


class DeviceUnavailableError(ValueError, RuntimeError):
    """``--device cuda`` asked on a machine without a usable GPU: a ValueError, so the commands end in
    one line with exit status 2, and a RuntimeError, as torch's own device errors are."""


def resolve_device(requested: str | torch.device, local_rank: int = 0) -> torch.device:
    """The device a process runs on: ``requested`` ``"auto"`` (CUDA when available), ``"cpu"``, ``"cuda"``
    (GPU ``local_rank % device_count``; DeviceUnavailableError without one), or a ``torch.device`` (taken as
    it is); ValueError for another name."""
    import torch

    if isinstance(requested, torch.device):
        return requested
    if requested not in DEVICES:
        raise ValueError(f"device: expected one of {DEVICES} or a torch.device, got {requested!r}")
    if requested == "cpu" or (requested == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise DeviceUnavailableError(
            "device 'cuda' requested but torch.cuda.is_available() is False; use --device cpu "
            "(or --device auto, which takes a GPU where there is one)"
        )
    return torch.device("cuda", local_rank % torch.cuda.device_count())
