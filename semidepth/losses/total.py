"""The multi-scale SemiDepth loss, ``L = sum_s l1 E_rec + l2 E_lr + l3 E_sup + l4 E_smooth``,
each term over both views (Amiri et al.; l3 is the recipe's, :mod:`semidepth.losses.recipes`).

A coarse scale's images are area-downsampled (Monodepth's ``resize_area``) and ``bf`` (baseline x
focal length in pixels: disparity = bf * rho) becomes ``bf * W_s / W``. E_rec compares each view
with its reconstruction from the other, warped by ``d = bf_s * rho``; E_lr = mean |rho_l - rho_r(x -
bf rho_l)| + mean |rho_r - rho_l(x + bf rho_r)|; E_sup is the mean ``|rho - rho_gt|`` (1/m) over the
valid LiDAR pixels of the batch (0, with zero gradient, when there is none; invalid pixels may hold
anything, NaN included). The census, smoothness and supervision formulas are a
:class:`~semidepth.losses.recipes.LossFormulas`; the ``released`` smoothness reproduces a
list-indexing slip of the authors' code (no y term), so that the option trains what that code
trained. A term of weight 0 is not computed (None).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from functools import partial
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor

from kitbase.errors import check_choice
from semidepth.losses.photometric import reconstruction_error
from semidepth.losses.recipes import PAPER, LossFormulas
from semidepth.losses.warp import (
    as_batch_scale,
    check_bchw,
    check_same_grid,
    reconstruct_left_from_right,
    reconstruct_right_from_left,
)


def left_right_consistency_maps(rho_left: Tensor, rho_right: Tensor, bf: Tensor | float) -> tuple[Tensor, Tensor]:
    """``(err_left, err_right)``, (B, 1, H, W) each, of two (B, 1, H, W) inverse depths (1/m);
    ``bf``: a number, (B,) or (B, 1, 1, 1)."""
    b, _, _, _ = check_bchw("rho_left", rho_left, channels=1)
    check_bchw("rho_right", rho_right, channels=1)
    check_same_grid("rho_left", rho_left, "rho_right", rho_right)
    scale = as_batch_scale("bf", bf, b, rho_left)
    right_in_left = reconstruct_left_from_right(rho_right, scale * rho_left)
    left_in_right = reconstruct_right_from_left(rho_left, scale * rho_right)
    return (rho_left - right_in_left).abs(), (rho_right - left_in_right).abs()


def left_right_consistency(rho_left: Tensor, rho_right: Tensor, bf: Tensor | float) -> Tensor:
    """E_lr, a scalar: the two maps' means summed."""
    err_left, err_right = left_right_consistency_maps(rho_left, rho_right, bf)
    return err_left.mean() + err_right.mean()


SOBEL_X = ((-1.0, 0.0, 1.0), (-2.0, 0.0, 2.0), (-1.0, 0.0, 1.0))


def _check_pair(rho: Tensor, image: Tensor, minimum: int) -> Tensor:
    check_bchw("rho", rho, channels=1)
    check_bchw("image", image)
    check_same_grid("rho", rho, "image", image)
    if min(rho.shape[-2:]) < minimum:
        raise ValueError(f"rho: smoothness needs H, W >= {minimum}, got shape {tuple(rho.shape)}")
    return image.to(rho.dtype)


def edge_aware_smoothness(rho: Tensor, image: Tensor) -> Tensor:
    """The paper's E_smooth, ``mean |d_x rho| exp(-|d_x I|) + mean |d_y rho| exp(-|d_y I|)`` (image
    gradients averaged over channels), of (B, 1, H, W) ``rho`` (H, W >= 2) and its (B, C, H, W) view."""
    image = _check_pair(rho, image, 2)
    rho_dx = (rho[..., :, 1:] - rho[..., :, :-1]).abs()
    rho_dy = (rho[..., 1:, :] - rho[..., :-1, :]).abs()
    img_dx = (image[..., :, 1:] - image[..., :, :-1]).abs().mean(dim=1, keepdim=True)
    img_dy = (image[..., 1:, :] - image[..., :-1, :]).abs().mean(dim=1, keepdim=True)
    return (rho_dx * torch.exp(-img_dx)).mean() + (rho_dy * torch.exp(-img_dy)).mean()


def sobel_x(x: Tensor) -> Tensor:
    """(B, 1, H, W): the horizontal 3x3 Sobel response of (B, C, H, W) ``x``'s channel sum, zero padding."""
    check_bchw("x", x)
    kernel = torch.tensor(SOBEL_X, dtype=x.dtype, device=x.device).view(1, 1, 3, 3)
    return F.conv2d(x.sum(dim=1, keepdim=True), kernel, padding=1)


def released_smoothness(rho: Tensor, image: Tensor, scale: int) -> Tensor:
    """The released code's E_smooth of scale ``scale`` (0: full resolution),
    ``mean |S_x rho| exp(-|S_x sum_c I_c|) / 2^scale``."""
    image = _check_pair(rho, image, 1)
    if isinstance(scale, bool) or not isinstance(scale, int) or scale < 0:
        raise ValueError(f"scale: expected an int >= 0, got {scale!r}")
    weight = torch.exp(-sobel_x(image).abs())
    return (sobel_x(rho).abs() * weight).mean() / 2**scale


RELEASED_MIN_RHO = 0.01  # 1/m: the released code's supervision mask, rho > 0.01


def as_bool_mask(name: str, mask: Tensor, like: Tensor) -> Tensor:
    """``mask`` (bool, or non-zero = valid) as a bool mask of ``like``'s shape (TypeError, ValueError)."""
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


Mode = Literal["semi", "unsupervised", "supervised"]
MODES: tuple[str, ...] = ("semi", "unsupervised", "supervised")


@dataclass(frozen=True)
class LossWeights:
    """The weights l1 (reconstruction), l2 (left_right), l3 (supervised), l4 (smoothness) and the
    photometric error's shares a1 (ssim), a2 (l1), a3 (census)."""

    reconstruction: float = 1.0
    left_right: float = 1.0
    supervised: float = PAPER.lidar_weight
    smoothness: float = 0.1
    ssim: float = 0.85
    l1: float = 0.15
    census: float = 0.08

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            is_number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not is_number or not math.isfinite(value) or value < 0:
                raise ValueError(f"LossWeights.{f.name}: expected a finite number >= 0, got {value!r}")

    def photometric(self) -> dict[str, float]:
        """a1-a3 as :func:`~semidepth.losses.photometric.reconstruction_error`'s keyword arguments."""
        return {"ssim_weight": self.ssim, "l1_weight": self.l1, "census_weight": self.census}


def effective_weights(weights: LossWeights = LossWeights(), mode: Mode = "semi", use_lr: bool = True) -> LossWeights:
    """The weights a training mode uses: ``unsupervised`` sets l3 = 0, ``supervised`` l1 = l2 = 0,
    ``use_lr=False`` l2 = 0; an unknown mode is a ValueError."""
    check_choice("mode", mode, MODES)
    if mode == "unsupervised":
        weights = replace(weights, supervised=0.0)
    elif mode == "supervised":
        weights = replace(weights, reconstruction=0.0, left_right=0.0)
    if not use_lr:
        weights = replace(weights, left_right=0.0)
    return weights


@dataclass(frozen=True)
class LossTerms:
    """:func:`total_loss`'s weighted total (to back-propagate) and each unweighted term, scalar
    tensors summed over scales and views (None: weight 0, not computed)."""

    total: Tensor
    reconstruction: Tensor | None
    left_right: Tensor | None
    supervised: Tensor | None
    smoothness: Tensor | None

    def scalars(self) -> dict[str, float]:
        """The computed terms as floats (this synchronises the device)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        return {name: float(value.detach()) for name, value in values.items() if value is not None}

    def __add__(self, other: LossTerms) -> LossTerms:
        """Term by term (None stays None)."""
        pairs = [(getattr(self, f.name), getattr(other, f.name)) for f in fields(LossTerms)]
        return LossTerms(*(x if y is None else y if x is None else x + y for x, y in pairs))


def _check_predictions(rho_left: Sequence[Tensor], rho_right: Sequence[Tensor], left: Tensor) -> None:
    if len(rho_left) == 0 or len(rho_left) != len(rho_right):
        raise ValueError(
            f"rho_left / rho_right: expected the same non-zero number of scales, got {len(rho_left)} and {len(rho_right)}"
        )
    b, _, h, w = left.shape
    for s, (rl, rr) in enumerate(zip(rho_left, rho_right)):
        check_bchw(f"rho_left[{s}]", rl, channels=1)
        check_bchw(f"rho_right[{s}]", rr, channels=1)
        if rl.shape != rr.shape or rl.shape[0] != b or rl.shape[2] > h or rl.shape[3] > w:
            raise ValueError(
                f"scale {s}: expected rho_left and rho_right of one shape (B={b}, 1, h<={h}, w<={w}), "
                f"got {tuple(rl.shape)} and {tuple(rr.shape)}"
            )


@dataclass(frozen=True)
class LidarTargets:
    """(B, 1, H, W) LiDAR inverse depth (1/m) and its bool validity, per view."""

    target_left: Tensor
    mask_left: Tensor
    target_right: Tensor
    mask_right: Tensor

    def check(self, left: Tensor) -> None:
        """Each target (B, 1, H, W) like ``left``, each mask a bool mask of its target's shape."""
        for view in ("left", "right"):
            t = getattr(self, f"target_{view}")
            check_bchw(f"target_{view}", t, channels=1)
            check_same_grid(f"target_{view}", t, "left", left)
            as_bool_mask(f"mask_{view}", getattr(self, f"mask_{view}"), t)


def _supervised(rho: Tensor, target: Tensor, mask: Tensor, supervision: str) -> Tensor:
    """E_sup of one view at one scale."""
    if supervision == "upsample-prediction":
        return masked_inverse_depth_l1(upsample_to(rho, tuple(target.shape[-2:])), target, mask)
    target_s, mask_s = downsample_target(target, mask, tuple(rho.shape[-2:]))
    return masked_inverse_depth_l1(rho, target_s, mask_s & (target_s > RELEASED_MIN_RHO))


def _scale_terms(
    views: tuple[Tensor, ...],
    bf: Tensor,
    lidar: LidarTargets | None,
    weights: LossWeights,
    formulas: LossFormulas,
    scale: int,
) -> LossTerms:
    """The terms of scale ``scale``: ``views`` (left, right, rho_left, rho_right) and ``bf`` (B, 1, 1, 1) at its size."""
    left, right, rho_left, rho_right = views
    rec = lr = sup = smooth = None
    if weights.reconstruction:
        photometric = weights.photometric() | {"census": formulas.census}
        left_rec = reconstruct_left_from_right(right, bf * rho_left)
        right_rec = reconstruct_right_from_left(left, bf * rho_right)
        rec = (
            reconstruction_error(left, left_rec, **photometric).mean()
            + reconstruction_error(right, right_rec, **photometric).mean()
        )
    if weights.left_right:
        lr = left_right_consistency(rho_left, rho_right, bf)
    if weights.supervised and lidar is not None:
        sup = _supervised(rho_left, lidar.target_left, lidar.mask_left, formulas.supervision)
        sup = sup + _supervised(rho_right, lidar.target_right, lidar.mask_right, formulas.supervision)
    if weights.smoothness:
        smoothness = (
            edge_aware_smoothness if formulas.smoothness == "paper" else partial(released_smoothness, scale=scale)
        )
        smooth = smoothness(rho_left, left) + smoothness(rho_right, right)
    terms = {"reconstruction": rec, "left_right": lr, "supervised": sup, "smoothness": smooth}
    total = rho_left.new_zeros(())
    for name, term in terms.items():
        if term is not None:
            total = total + getattr(weights, name) * term
    return LossTerms(total=total, **terms)


def total_loss(
    left: Tensor,
    right: Tensor,
    rho_left: Sequence[Tensor],
    rho_right: Sequence[Tensor],
    bf: Tensor | float,
    lidar: LidarTargets | None = None,
    weights: LossWeights = LossWeights(),
    formulas: LossFormulas = PAPER.formulas,
) -> LossTerms:
    """The multi-scale SemiDepth loss of one stereo batch.

    Args:
        left, right: (B, 3, H, W) images in [0, 1].
        rho_left, rho_right: per-scale inverse depths (1/m), finest first, (B, 1, H_s, W_s).
        bf: a number, (B,) or (B, 1, 1, 1): baseline x focal length in pixels at width W.
        lidar: the LiDAR targets, required when ``weights.supervised > 0``.

    Raises:
        TypeError, ValueError: bad shapes, or a missing target with a non-zero supervised weight.
    """
    b, _, h, w = check_bchw("left", left, channels=3)
    check_bchw("right", right, channels=3)
    if right.shape != left.shape:
        raise ValueError(f"left and right must have the same shape, got {tuple(left.shape)} and {tuple(right.shape)}")
    _check_predictions(rho_left, rho_right, left)
    bf_full = as_batch_scale("bf", bf, b, rho_left[0])
    if weights.supervised:
        if lidar is None:
            raise ValueError("lidar is required when weights.supervised > 0 (got None); use mode='unsupervised'")
        lidar.check(left)
    if not isinstance(formulas, LossFormulas):
        raise TypeError(f"formulas: expected LossFormulas, got {type(formulas).__name__}")
    result: LossTerms | None = None
    for scale, (rl, rr) in enumerate(zip(rho_left, rho_right)):
        size = tuple(rl.shape[-2:])
        images = (left.to(rl.dtype), right.to(rl.dtype))
        if size != (h, w):  # the mean of each block, Monodepth's resize_area
            images = tuple(F.interpolate(x, size=size, mode="area") for x in images)
        terms = _scale_terms((*images, rl, rr), bf_full * (size[1] / w), lidar, weights, formulas, scale)
        result = terms if result is None else result + terms
    return result
