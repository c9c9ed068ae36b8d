"""Differentiable horizontal warping of rectified stereo views, and the losses' shape checks.

A point at column ``x`` of the LEFT image is at ``x - d`` in the RIGHT one (``d``: the left
disparity in pixels). Sampling is bilinear (``grid_sample``, ``align_corners=True``: pixel
centres at ``0 .. W-1``, so an integer disparity copies pixels exactly); samples outside the
image take the border column's value, as Monodepth's sampler does.
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor

Direction = Literal["left_from_right", "right_from_left"]
_SIGNS: dict[str, float] = {"left_from_right": -1.0, "right_from_left": 1.0}


def check_bchw(name: str, tensor: Tensor, channels: int | None = None) -> tuple[int, int, int, int]:
    """The shape of a floating (B, C, H, W) tensor (C == ``channels`` unless None); TypeError for
    another dtype, ValueError for another shape."""
    if not isinstance(tensor, Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(tensor).__name__}")
    if not tensor.is_floating_point():
        raise TypeError(f"{name}: expected a floating-point tensor, got dtype {tensor.dtype}")
    if tensor.ndim != 4:
        raise ValueError(f"{name}: expected shape (B, C, H, W), got {tuple(tensor.shape)}")
    if channels is not None and tensor.shape[1] != channels:
        raise ValueError(
            f"{name}: expected {channels} channel(s), i.e. shape (B, {channels}, H, W), got {tuple(tensor.shape)}"
        )
    return tuple(tensor.shape)


def check_same_grid(name_a: str, a: Tensor, name_b: str, b: Tensor) -> None:
    """Raise a ValueError unless two (B, C, H, W) tensors share B, H and W."""
    if a.shape[0] != b.shape[0] or a.shape[-2:] != b.shape[-2:]:
        raise ValueError(
            f"{name_a} and {name_b} must share batch size and H x W: got {tuple(a.shape)} and {tuple(b.shape)}"
        )


def as_batch_scale(name: str, value: Tensor | float, batch: int, like: Tensor) -> Tensor:
    """A number, 0-d, (B,) or (B, 1, 1, 1) scale (such as baseline x focal) as (B, 1, 1, 1), of
    ``like``'s dtype and device; any other shape is a ValueError."""
    v = torch.as_tensor(value, dtype=like.dtype, device=like.device)
    if v.ndim == 0:
        return v.expand(batch).reshape(batch, 1, 1, 1)
    if v.shape in ((batch,), (batch, 1, 1, 1)):
        return v.reshape(batch, 1, 1, 1)
    raise ValueError(f"{name}: expected a number or shape ({batch},) or ({batch}, 1, 1, 1), got {tuple(v.shape)}")


def warp_horizontal(image: Tensor, disparity: Tensor, direction: Direction) -> Tensor:
    """(B, C, H, W) ``image`` sampled at ``(y, x - d)`` (``left_from_right``) or ``(y, x + d)``
    (``right_from_left``), ``d`` the (B, 1, H, W) disparity in pixels of the view rebuilt; ValueError
    for bad shapes, W < 2 or an unknown ``direction``."""
    b, _, h, w = check_bchw("image", image)
    check_bchw("disparity", disparity, channels=1)
    check_same_grid("image", image, "disparity", disparity)
    if direction not in _SIGNS:
        raise ValueError(f"direction: expected one of {sorted(_SIGNS)}, got {direction!r}")
    if w < 2:
        raise ValueError(f"image: horizontal warping needs W >= 2, got W={w}")
    xs = torch.arange(w, dtype=image.dtype, device=image.device).view(1, 1, w)
    grid_x = (xs + _SIGNS[direction] * disparity.to(image.dtype)[:, 0]) * (2.0 / (w - 1)) - 1.0
    if h > 1:
        ys = torch.arange(h, dtype=image.dtype, device=image.device) * (2.0 / (h - 1)) - 1.0
    else:
        ys = torch.full((1,), -1.0, dtype=image.dtype, device=image.device)
    grid = torch.stack((grid_x, ys.view(1, h, 1).expand(b, h, w)), dim=-1)
    return F.grid_sample(image, grid, mode="bilinear", padding_mode="border", align_corners=True)


def reconstruct_left_from_right(right: Tensor, disp_left: Tensor) -> Tensor:
    """The left view rebuilt from a right-view map, sampled at ``x - disp_left``."""
    return warp_horizontal(right, disp_left, "left_from_right")


def reconstruct_right_from_left(left: Tensor, disp_right: Tensor) -> Tensor:
    """The right view rebuilt from a left-view map, sampled at ``x + disp_right``."""
    return warp_horizontal(left, disp_right, "right_from_left")
