"""Supervised term on sparse LiDAR targets (E_supervised).

The target is given as inverse depth ``rho_gt = 1 / Z`` (1/m) with an explicit validity
mask; pixels without a return carry any value (even NaN or inf) and are ignored. The
term of one view is the mean of ``|rho - rho_gt|`` over the valid pixels of the whole
batch; with no valid pixel at all it is 0 (and its gradient is 0, not NaN).

Two ways to supervise a coarse scale (``supervision``, an ingredient of the recipes in
:mod:`semidepth.losses.recipes`); neither ever interpolates a sparse target:

- ``upsample-prediction`` (recipe ``paper``): the prediction is upsampled bilinearly to the
  full-resolution target (:func:`upsample_to`), so every target pixel and its exact value
  is used at every scale.
- ``downsample-target`` (recipe ``released``), the authors' released code: the target is
  brought to the scale by nearest-neighbour sampling (:func:`downsample_target`: target
  pixel (i, j) of the scale takes the full-resolution pixel containing its centre,
  ``(floor((i + 0.5) H / h), floor((j + 0.5) W / w))``, valid or not; TF1's legacy
  sampling takes ``floor(i H / h)``, half a pixel off; we keep the pixel-centre convention
  of the cache), and only pixels with rho > 0.01 1/m (depth below 100 m:
  :data:`RELEASED_MIN_RHO`) count, at every scale including the finest. Coarse scales thus
  see about 1 / 4^s of the points.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from semidepth.losses.warp import check_bchw


def as_bool_mask(name: str, mask: Tensor, like: Tensor) -> Tensor:
    """``mask`` ((B, 1, H, W) bool, or numeric: non-zero = valid; ``name`` for the message) as a
    bool mask of ``like``'s shape.

    Raises:
        TypeError: ``mask`` is not a tensor.
        ValueError: its shape differs from ``like``'s.
    """
    if not isinstance(mask, Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(mask).__name__}")
    if mask.shape != like.shape:
        raise ValueError(f"{name}: expected shape {tuple(like.shape)}, got {tuple(mask.shape)}")
    return mask if mask.dtype == torch.bool else mask != 0


def masked_inverse_depth_l1(rho: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Mean absolute inverse-depth error over the pixels that have a target.

    Args:
        rho: (B, 1, H, W) predicted inverse depth (1/m).
        target: (B, 1, H, W) target inverse depth 1/Z (1/m); values at invalid pixels are
            ignored, whatever they are.
        mask: (B, 1, H, W) bool (or non-zero = valid) validity of ``target``.

    Returns:
        Scalar tensor: sum over valid pixels of |rho - target| / number of valid pixels,
        or 0 when there is none.

    Raises:
        TypeError, ValueError: bad dtypes or shapes.
    """
    check_bchw("rho", rho, channels=1)
    check_bchw("target", target, channels=1)
    if target.shape != rho.shape:
        raise ValueError(f"target: expected shape {tuple(rho.shape)} (that of rho), got {tuple(target.shape)}")
    valid = as_bool_mask("mask", mask, rho)
    # Invalid pixels take the (detached) prediction as target: their error and gradient are
    # exactly 0, and a NaN/inf stored there cannot leak into the gradients.
    safe_target = torch.where(valid, target.to(rho.dtype), rho.detach())
    abs_err = (rho - safe_target).abs()
    count = valid.sum().clamp(min=1).to(rho.dtype)
    return abs_err.sum() / count


RELEASED_MIN_RHO = 0.01  # 1/m: the released code's supervision mask, rho > 0.01


def downsample_target(target: Tensor, mask: Tensor, size: tuple[int, int]) -> tuple[Tensor, Tensor]:
    """Nearest-neighbour sampling of a sparse target (and its mask) to ``size`` = (h, w).

    Args:
        target: (B, 1, H, W) inverse depth; values at invalid pixels are kept as they are
            (the mask says which are valid).
        mask: (B, 1, H, W) bool (or non-zero = valid).
        size: (h, w) with h <= H and w <= W.

    Returns:
        ``(target_s, mask_s)``, (B, 1, h, w) each (mask_s bool): pixel (i, j) is the input's
        pixel ``(floor((i + 0.5) * H / h), floor((j + 0.5) * W / w))``; the identity at (H, W).

    Raises:
        TypeError, ValueError: bad shapes, or a size larger than the target.
    """
    check_bchw("target", target, channels=1)
    valid = as_bool_mask("mask", mask, target)
    (big_h, big_w), (h, w) = target.shape[-2:], size
    if not (1 <= h <= big_h and 1 <= w <= big_w):
        raise ValueError(f"size: expected (h, w) within the target's {(big_h, big_w)}, got {tuple(size)}")
    rows = torch.div((2 * torch.arange(h, device=target.device) + 1) * big_h, 2 * h, rounding_mode="floor")
    cols = torch.div((2 * torch.arange(w, device=target.device) + 1) * big_w, 2 * w, rounding_mode="floor")
    return target[..., rows[:, None], cols[None, :]], valid[..., rows[:, None], cols[None, :]]


def upsample_to(rho: Tensor, size: tuple[int, int]) -> Tensor:
    """Bilinearly upsample a (B, 1, h, w) map to ``size`` = (H, W) (identity if already H x W).

    Uses ``align_corners=False`` (pixel areas aligned, as F.interpolate's default).

    Args:
        rho: (B, 1, h, w).
        size: target (H, W).

    Returns:
        (B, 1, H, W).
    """
    check_bchw("rho", rho)
    if tuple(rho.shape[-2:]) == tuple(size):
        return rho
    return F.interpolate(rho, size=size, mode="bilinear", align_corners=False)
