"""Numeric precision of the training step: which autocast dtype, and whether a gradient scaler.

``--precision`` takes one of :data:`PRECISIONS`:

* ``auto`` (default): bfloat16 autocast on a CUDA device that supports it (Ampere and
  newer: A100, H100, ...), float16 autocast with a gradient scaler on older GPUs, and
  float32 on the CPU (``bf16`` is an option there: 1.7x faster on the project's CPU
  machine, but it changes what a run computes; see ``bench/results/train_speed.md``).
* ``bf16``: bfloat16 autocast (no scaler: bfloat16 has float32's exponent range).
* ``fp16``: float16 autocast with ``torch.amp.GradScaler`` (CUDA only).
* ``fp32``: no autocast.

Only the network's forward pass runs under autocast; the losses are computed in float32
on float32 copies of the predictions (see :mod:`semidepth.train.loop`).

:func:`resolve_precision` is a pure function of the request and the device's
capabilities, so the CUDA choices are tested on machines without a GPU.
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass

import torch

PRECISIONS = ("auto", "bf16", "fp16", "fp32")


@dataclass(frozen=True)
class Precision:
    """A resolved precision.

    Attributes:
        name: ``"bf16"``, ``"fp16"`` or ``"fp32"``.
        autocast_dtype: the dtype of the autocast region, or None for none.
        grad_scaler: whether the loss must be scaled (float16 only).
    """

    name: str
    autocast_dtype: torch.dtype | None
    grad_scaler: bool


FP32 = Precision("fp32", None, False)
BF16 = Precision("bf16", torch.bfloat16, False)
FP16 = Precision("fp16", torch.float16, True)


def resolve_precision(requested: str, device_type: str, bf16_supported: bool) -> Precision:
    """The precision a run uses.

    Args:
        requested: one of :data:`PRECISIONS`.
        device_type: ``"cuda"`` or ``"cpu"``.
        bf16_supported: whether the device computes bfloat16 natively
            (``torch.cuda.is_bf16_supported()`` on CUDA; ignored on the CPU).

    Returns:
        The Precision.

    Raises:
        ValueError: an unknown request, ``fp16`` on the CPU (no gradient scaling there), or
            ``bf16`` on a GPU without bfloat16.
    """
    if requested not in PRECISIONS:
        raise ValueError(f"precision: expected one of {PRECISIONS}, got {requested!r}")
    if device_type not in ("cuda", "cpu"):
        raise ValueError(f"precision: expected device type 'cuda' or 'cpu', got {device_type!r}")
    if requested == "fp32":
        return FP32
    if device_type == "cpu":
        if requested == "fp16":
            raise ValueError(
                "precision 'fp16' needs a CUDA device (float16 with gradient scaling); "
                "on the CPU use 'fp32' (default) or 'bf16'"
            )
        return BF16 if requested == "bf16" else FP32
    if requested == "auto":
        return BF16 if bf16_supported else FP16
    if requested == "bf16" and not bf16_supported:
        raise ValueError("precision 'bf16': this GPU does not support bfloat16; use 'fp16' or 'auto'")
    return BF16 if requested == "bf16" else FP16


def device_precision(requested: str, device: torch.device) -> Precision:
    """:func:`resolve_precision` for an actual device (asks CUDA whether it supports bfloat16)."""
    bf16 = device.type == "cuda" and torch.cuda.is_bf16_supported()
    return resolve_precision(requested, device.type, bf16)


def autocast(precision: Precision, device_type: str) -> AbstractContextManager:
    """The autocast context of the forward pass (a no-op for fp32)."""
    if precision.autocast_dtype is None:
        return nullcontext()
    return torch.autocast(device_type, dtype=precision.autocast_dtype)


def make_scaler(precision: Precision, device_type: str) -> torch.amp.GradScaler | None:
    """A gradient scaler where the precision needs one, else None."""
    return torch.amp.GradScaler(device_type) if precision.grad_scaler else None
