"""A loader batch on the training device: 8-bit images become float32 in [0, 1] there, and the masks
``mask_left`` / ``mask_right`` (bool, ``rho != 0``) are added; ``index`` stays on the host (only the
augmentation's seeding reads it). The copies are asynchronous when the loader pinned the batch.
"""

from __future__ import annotations

import torch
from torch import Tensor

from semidepth.data.sample import IMAGE_KEYS, MASK_OF, TARGET_KEYS, to_float


def to_device(batch: dict[str, Tensor], device: torch.device) -> dict[str, Tensor]:
    """Move a collated batch of contract samples (:mod:`semidepth.data.sample`) to ``device`` and decode it
    there (a new dict). ValueError: images not uint8 (B, 3, H, W), or targets not float32 (B, 1, H, W)."""
    for key in IMAGE_KEYS:
        image = batch[key]
        if image.dtype != torch.uint8 or image.ndim != 4 or image.shape[1] != 3:
            raise ValueError(f"batch[{key!r}]: expected (B, 3, H, W) uint8, got {tuple(image.shape)} {image.dtype}")
    size = (batch["left"].shape[0], 1, *batch["left"].shape[-2:])
    for key in TARGET_KEYS:
        if batch[key].dtype != torch.float32 or tuple(batch[key].shape) != size:
            raise ValueError(
                f"batch[{key!r}]: expected {size} float32, got {tuple(batch[key].shape)} {batch[key].dtype}"
            )
    out: dict[str, Tensor] = {"index": batch["index"]}
    for key in IMAGE_KEYS:
        out[key] = to_float(batch[key].to(device, non_blocking=True))
    for key in TARGET_KEYS:
        rho = batch[key].to(device, non_blocking=True)
        out[key] = rho
        # != 0, not > 0: a NaN or negative target (a broken cache) then reaches the loss and
        # stops the run with NonFiniteLossError instead of vanishing from the supervision.
        out[MASK_OF[key]] = rho != 0
    out["bf"] = batch["bf"].to(device, non_blocking=True)
    return out
