"""The supervised term on sparse LiDAR targets (E_sup): the mean ``|rho - rho_gt|`` (1/m) over
the valid pixels of the batch (0, with zero gradient, when there is none); invalid pixels may
hold anything, NaN included.

A coarse scale is supervised by ``upsample-prediction`` (:func:`upsample_to`: the prediction
brought bilinearly to the full-resolution target) or ``downsample-target`` (the released code:
:func:`downsample_target`, nearest at pixel centres, and rho > :data:`RELEASED_MIN_RHO`).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from semidepth.losses.warp import check_bchw

RELEASED_MIN_RHO = 0.01  # 1/m: the released code's supervision mask, rho > 0.01


def as_bool_mask(name: str, mask: Tensor, like: Tensor) -> Tensor:
    """``mask`` (bool, or non-zero = valid) as a bool mask of ``like``'s shape.

    Raises:
        TypeError: not a tensor. ValueError: another shape.
    """
    if not isinstance(mask, Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(mask).__name__}")
    if mask.shape != like.shape:
        raise ValueError(f"{name}: expected shape {tuple(like.shape)}, got {tuple(mask.shape)}")
    return mask if mask.dtype == torch.bool else mask != 0


def masked_inverse_depth_l1(rho: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """A scalar: the mean |rho - target| over ``mask``'s pixels, all three (B, 1, H, W); 0 with none."""
    check_bchw("rho", rho, channels=1)
    check_bchw("target", target, channels=1)
    if target.shape != rho.shape:
        raise ValueError(f"target: expected shape {tuple(rho.shape)} (that of rho), got {tuple(target.shape)}")
    valid = as_bool_mask("mask", mask, rho)
    # Invalid pixels take the detached prediction: error and gradient 0, no NaN leaks in.
    safe_target = torch.where(valid, target.to(rho.dtype), rho.detach())
    return (rho - safe_target).abs().sum() / valid.sum().clamp(min=1).to(rho.dtype)


def downsample_target(target: Tensor, mask: Tensor, size: tuple[int, int]) -> tuple[Tensor, Tensor]:
    """``(target_s, mask_s)`` at ``size`` = (h, w) <= (H, W): pixel (i, j) is the input's
    ``(floor((i + 0.5) H / h), floor((j + 0.5) W / w))`` (TF1 takes ``floor(i H / h)``, half a
    pixel off; this is the cache's pixel-centre rule)."""
    check_bchw("target", target, channels=1)
    valid = as_bool_mask("mask", mask, target)
    (big_h, big_w), (h, w) = target.shape[-2:], size
    if not (1 <= h <= big_h and 1 <= w <= big_w):
        raise ValueError(f"size: expected (h, w) within the target's {(big_h, big_w)}, got {tuple(size)}")
    rows = torch.div((2 * torch.arange(h, device=target.device) + 1) * big_h, 2 * h, rounding_mode="floor")
    cols = torch.div((2 * torch.arange(w, device=target.device) + 1) * big_w, 2 * w, rounding_mode="floor")
    return target[..., rows[:, None], cols[None, :]], valid[..., rows[:, None], cols[None, :]]


def upsample_to(rho: Tensor, size: tuple[int, int]) -> Tensor:
    """(B, 1, h, w) ``rho`` bilinearly at ``size`` (``align_corners=False``); itself at that size."""
    check_bchw("rho", rho)
    if tuple(rho.shape[-2:]) == tuple(size):
        return rho
    return F.interpolate(rho, size=size, mode="bilinear", align_corners=False)
