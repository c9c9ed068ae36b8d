"""Differentiable horizontal warping of rectified stereo views.

Convention (rectified pair, positive disparities): a scene point seen at column ``x``
in the LEFT image is seen at column ``x - d`` in the RIGHT image, where ``d`` is the
left disparity in pixels at that image's width. Hence

* the LEFT view is reconstructed from the RIGHT one by sampling the right image at
  ``x - d_left`` (:func:`reconstruct_left_from_right`);
* the RIGHT view is reconstructed from the LEFT one by sampling the left image at
  ``x + d_right`` (:func:`reconstruct_right_from_left`).

Sampling is bilinear through :func:`torch.nn.functional.grid_sample` with
``align_corners=True``: pixel centres are the integer coordinates ``0 .. W-1`` and
the normalised grid value ``-1`` / ``+1`` hits the centre of the first / last
column exactly, so an integer disparity copies pixels exactly and a fractional one
interpolates linearly between the two neighbouring columns. Rows are never mixed.

Border handling: ``padding_mode="border"``: a sample that falls left of column 0
(right of column ``W-1``) takes the value of column 0 (``W-1``), as Monodepth's
bilinear sampler does; no zeros are pulled into the image.

The module also holds the small shape checks that the loss functions share.
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor

Direction = Literal["left_from_right", "right_from_left"]
_SIGNS: dict[str, float] = {"left_from_right": -1.0, "right_from_left": 1.0}


def check_bchw(name: str, tensor: Tensor, channels: int | None = None) -> tuple[int, int, int, int]:
    """Check that ``tensor`` is a floating (B, C, H, W) tensor and return its shape.

    Args:
        name: how the caller calls the tensor, for the error message.
        tensor: the tensor to check.
        channels: the required number of channels C, or None for any.

    Returns:
        The shape ``(B, C, H, W)``.

    Raises:
        TypeError: ``tensor`` is not a floating-point torch.Tensor.
        ValueError: it is not 4-D, or C differs from ``channels``.
    """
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
    b, c, h, w = tensor.shape
    return b, c, h, w


def check_same_grid(name_a: str, a: Tensor, name_b: str, b: Tensor) -> None:
    """Check that two (B, C, H, W) tensors share B, H and W (channels may differ).

    Raises:
        ValueError: the batch size or the spatial size differ.
    """
    if a.shape[0] != b.shape[0] or a.shape[-2:] != b.shape[-2:]:
        raise ValueError(
            f"{name_a} and {name_b} must share batch size and H x W: got {tuple(a.shape)} and {tuple(b.shape)}"
        )


def as_batch_scale(name: str, value: Tensor | float, batch: int, like: Tensor) -> Tensor:
    """Bring a per-sample scale (such as baseline x focal) to shape (B, 1, 1, 1).

    Args:
        name: how the caller calls the value, for the error message.
        value: a Python number, a 0-d tensor, a (B,) tensor or a (B, 1, 1, 1) tensor.
        batch: the batch size B.
        like: a tensor whose dtype and device the result takes.

    Returns:
        A (B, 1, 1, 1) tensor (a number or 0-d tensor is broadcast to every sample).

    Raises:
        ValueError: the shape is none of the accepted ones.
    """
    v = torch.as_tensor(value, dtype=like.dtype, device=like.device)
    if v.ndim == 0:
        return v.expand(batch).reshape(batch, 1, 1, 1)
    if v.shape in ((batch,), (batch, 1, 1, 1)):
        return v.reshape(batch, 1, 1, 1)
    raise ValueError(f"{name}: expected a number or shape ({batch},) or ({batch}, 1, 1, 1), got {tuple(v.shape)}")


def warp_horizontal(image: Tensor, disparity: Tensor, direction: Direction) -> Tensor:
    """Resample ``image`` along its rows by a per-pixel disparity (bilinear, differentiable).

    Output pixel ``(y, x)`` is ``image`` at ``(y, x - d)`` for ``"left_from_right"``
    and at ``(y, x + d)`` for ``"right_from_left"``, with ``d = disparity[y, x]``,
    linear interpolation between columns and border replication outside.

    Args:
        image: (B, C, H, W) the view to sample from (the RIGHT view for
            ``"left_from_right"``, the LEFT view for ``"right_from_left"``).
        disparity: (B, 1, H, W) disparity in pixels of the view being reconstructed,
            at width W; positive for points in front of the rig.
        direction: ``"left_from_right"`` (sample at x - d) or ``"right_from_left"``
            (sample at x + d).

    Returns:
        (B, C, H, W) the reconstructed view, same dtype as ``image``.

    Raises:
        ValueError: bad shapes, W < 2, or an unknown ``direction``.
    """
    b, _, h, w = check_bchw("image", image)
    check_bchw("disparity", disparity, channels=1)
    check_same_grid("image", image, "disparity", disparity)
    if direction not in _SIGNS:
        raise ValueError(f"direction: expected one of {sorted(_SIGNS)}, got {direction!r}")
    if w < 2:
        raise ValueError(f"image: horizontal warping needs W >= 2, got W={w}")
    disparity = disparity.to(image.dtype)
    xs = torch.arange(w, dtype=image.dtype, device=image.device).view(1, 1, w)
    # Normalise with align_corners=True: column x -> 2 x / (W - 1) - 1.
    x_src = xs + _SIGNS[direction] * disparity[:, 0]
    grid_x = x_src * (2.0 / (w - 1)) - 1.0
    if h > 1:
        ys = torch.arange(h, dtype=image.dtype, device=image.device) * (2.0 / (h - 1)) - 1.0
    else:
        ys = torch.full((1,), -1.0, dtype=image.dtype, device=image.device)
    grid_y = ys.view(1, h, 1).expand(b, h, w)
    grid = torch.stack((grid_x, grid_y), dim=-1)
    return F.grid_sample(image, grid, mode="bilinear", padding_mode="border", align_corners=True)


def reconstruct_left_from_right(right: Tensor, disp_left: Tensor) -> Tensor:
    """(B, C, H, W) left view rebuilt from ``right`` (any (B, C, H, W) right-view map) by sampling
    it at ``x - disp_left`` ((B, 1, H, W) left disparity in pixels at width W)."""
    return warp_horizontal(right, disp_left, "left_from_right")


def reconstruct_right_from_left(left: Tensor, disp_right: Tensor) -> Tensor:
    """(B, C, H, W) right view rebuilt from ``left`` (any (B, C, H, W) left-view map) by sampling
    it at ``x + disp_right`` ((B, 1, H, W) right disparity in pixels at width W)."""
    return warp_horizontal(left, disp_right, "right_from_left")
