"""The combined multi-scale SemiDepth loss.

For each output scale s (full, 1/2, 1/4, 1/8 resolution from the network):

    L_s = l1 E_rec + l2 E_lr + l3 E_sup + l4 E_smooth,      L = sum_s L_s

each term taken over both views (Amiri et al.; defaults l1 = 1, l2 = 1, l4 = 0.1 as in
the paper, l3 the ``paper`` recipe's 150; the authors' released code used 15, see
:mod:`semidepth.losses.recipes`). Which formula the census, smoothness and supervised
terms use is given by a :class:`~semidepth.losses.recipes.LossFormulas` (default: the
``paper`` recipe's).

* Images for a coarse scale are downsampled with area interpolation (mean of each
  2^s x 2^s block, Monodepth's ``resize_area``); ``bf`` becomes ``bf * W_s / W``.
* E_rec: mean of :func:`~semidepth.losses.photometric.reconstruction_error` between each
  view and its reconstruction from the other view, warped with d = bf_s * rho, with the
  census normalisation of ``formulas.census``.
* E_lr: :func:`~semidepth.losses.consistency.left_right_consistency` at the scale.
* E_sup, ``formulas.supervision``: ``upsample-prediction`` upsamples every scale's
  prediction (bilinear) to the full-resolution target and compares there, so that sparse
  targets are never interpolated and every LiDAR point keeps its exact value at every
  scale; ``downsample-target`` (the released code) samples the target to the scale
  (nearest) and keeps rho > 0.01 (:func:`~semidepth.losses.supervised.downsample_target`).
* E_smooth, ``formulas.smoothness``: ``paper`` is
  :func:`~semidepth.losses.smoothness.edge_aware_smoothness` against the view's image at
  the scale; ``released`` is :func:`~semidepth.losses.smoothness.released_smoothness`
  (Sobel, x only, / 2^s).

A term whose weight is 0 is not computed and is reported as None.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Literal

import torch.nn.functional as F
from torch import Tensor

from semidepth.losses.consistency import left_right_consistency
from semidepth.losses.photometric import reconstruction_error
from semidepth.losses.recipes import PAPER, LossFormulas
from semidepth.losses.smoothness import edge_aware_smoothness, released_smoothness
from semidepth.losses.supervised import (
    RELEASED_MIN_RHO,
    as_bool_mask,
    downsample_target,
    masked_inverse_depth_l1,
    upsample_to,
)
from semidepth.losses.warp import (
    as_batch_scale,
    check_bchw,
    check_same_grid,
    reconstruct_left_from_right,
    reconstruct_right_from_left,
)

Mode = Literal["semi", "unsupervised", "supervised"]
MODES: tuple[str, ...] = ("semi", "unsupervised", "supervised")


@dataclass(frozen=True)
class LossWeights:
    """Weights of the SemiDepth loss.

    Attributes:
        reconstruction: l1, weight of the photometric term E_rec.
        left_right: l2, weight of the left-right consistency E_lr.
        supervised: l3, weight of the LiDAR term E_sup (default: the ``paper`` recipe's 150;
            the released code's is 15).
        smoothness: l4, weight of the edge-aware smoothness E_smooth.
        ssim: a1, SSIM share of the per-pixel photometric error.
        l1: a2, absolute-difference share of the photometric error.
        census: a3, census share of the photometric error.
    """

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
        """a1-a3 as the keyword arguments of :func:`~semidepth.losses.photometric.reconstruction_error`."""
        return {"ssim_weight": self.ssim, "l1_weight": self.l1, "census_weight": self.census}


def effective_weights(weights: LossWeights = LossWeights(), mode: Mode = "semi", use_lr: bool = True) -> LossWeights:
    """The weights a training mode actually uses.

    Args:
        weights: the configured weights.
        mode: ``"semi"`` (all terms), ``"unsupervised"`` (no LiDAR term: l3 = 0) or
            ``"supervised"`` (LiDAR and smoothness only: l1 = l2 = 0).
        use_lr: False sets l2 = 0 (no left-right consistency).

    Returns:
        A new LossWeights.

    Raises:
        ValueError: an unknown ``mode``.
    """
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
    if mode == "unsupervised":
        weights = replace(weights, supervised=0.0)
    elif mode == "supervised":
        weights = replace(weights, reconstruction=0.0, left_right=0.0)
    if not use_lr:
        weights = replace(weights, left_right=0.0)
    return weights


@dataclass(frozen=True)
class LossTerms:
    """Result of :func:`total_loss`: the weighted total and each unweighted term.

    Every term is a scalar tensor summed over the scales and over both views, or None
    when its weight was 0 and it was not computed.

    Attributes:
        total: sum over scales of the weighted terms; what to back-propagate.
        reconstruction: E_rec.
        left_right: E_lr.
        supervised: E_sup.
        smoothness: E_smooth.
    """

    total: Tensor
    reconstruction: Tensor | None
    left_right: Tensor | None
    supervised: Tensor | None
    smoothness: Tensor | None

    def scalars(self) -> dict[str, float]:
        """The computed terms as Python floats (for logging; this synchronises the device)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        return {name: float(value.detach()) for name, value in values.items() if value is not None}


def _check_predictions(rho_left: Sequence[Tensor], rho_right: Sequence[Tensor], left: Tensor) -> None:
    """Check the per-scale predictions against the full-resolution left image."""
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


def _checked_targets(
    left: Tensor,
    target_left: Tensor | None,
    mask_left: Tensor | None,
    target_right: Tensor | None,
    mask_right: Tensor | None,
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Check that both views' targets and masks are given, (B, 1, H, W) like ``left``."""
    named = {"target_left": target_left, "mask_left": mask_left, "target_right": target_right, "mask_right": mask_right}
    for name, t in named.items():
        if t is None:
            raise ValueError(f"{name} is required when weights.supervised > 0 (got None); use mode='unsupervised'")
    for view in ("left", "right"):
        t_name, m_name = f"target_{view}", f"mask_{view}"
        t, m = named[t_name], named[m_name]
        check_bchw(t_name, t, channels=1)
        check_same_grid(t_name, t, "left", left)
        as_bool_mask(m_name, m, t)
    return target_left, mask_left, target_right, mask_right


def _add_terms(a: LossTerms, b: LossTerms) -> LossTerms:
    """Term-by-term sum of two LossTerms (None stays None)."""
    summed = {}
    for f in fields(LossTerms):
        x, y = getattr(a, f.name), getattr(b, f.name)
        summed[f.name] = x if y is None else y if x is None else x + y
    return LossTerms(**summed)


def _supervised(rho: Tensor, target: Tensor, mask: Tensor, supervision: str) -> Tensor:
    """E_sup of one view at one scale, by the ``supervision`` formula."""
    if supervision == "upsample-prediction":
        return masked_inverse_depth_l1(upsample_to(rho, tuple(target.shape[-2:])), target, mask)
    target_s, mask_s = downsample_target(target, mask, tuple(rho.shape[-2:]))
    return masked_inverse_depth_l1(rho, target_s, mask_s & (target_s > RELEASED_MIN_RHO))


def _scale_terms(
    left: Tensor,
    right: Tensor,
    rho_left: Tensor,
    rho_right: Tensor,
    bf: Tensor,
    targets: tuple[Tensor, Tensor, Tensor, Tensor] | None,
    weights: LossWeights,
    formulas: LossFormulas,
    scale: int,
) -> LossTerms:
    """The terms of scale ``scale``; images and ``bf`` (B, 1, 1, 1) already at its size."""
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
    if weights.supervised and targets is not None:
        target_left, mask_left, target_right, mask_right = targets
        sup = _supervised(rho_left, target_left, mask_left, formulas.supervision) + _supervised(
            rho_right, target_right, mask_right, formulas.supervision
        )
    if weights.smoothness:
        if formulas.smoothness == "paper":
            smooth = edge_aware_smoothness(rho_left, left) + edge_aware_smoothness(rho_right, right)
        else:
            smooth = released_smoothness(rho_left, left, scale) + released_smoothness(rho_right, right, scale)
    total = rho_left.new_zeros(())
    for weight, term in (
        (weights.reconstruction, rec),
        (weights.left_right, lr),
        (weights.supervised, sup),
        (weights.smoothness, smooth),
    ):
        if term is not None:
            total = total + weight * term
    return LossTerms(total=total, reconstruction=rec, left_right=lr, supervised=sup, smoothness=smooth)


def total_loss(
    left: Tensor,
    right: Tensor,
    rho_left: Sequence[Tensor],
    rho_right: Sequence[Tensor],
    bf: Tensor | float,
    target_left: Tensor | None = None,
    mask_left: Tensor | None = None,
    target_right: Tensor | None = None,
    mask_right: Tensor | None = None,
    weights: LossWeights = LossWeights(),
    formulas: LossFormulas = PAPER.formulas,
) -> LossTerms:
    """The multi-scale SemiDepth loss of one stereo batch.

    Args:
        left: (B, 3, H, W) left image, values in [0, 1].
        right: (B, 3, H, W) right image.
        rho_left: per-scale left inverse depths (1/m), finest first, each (B, 1, H_s, W_s)
            (DepthNet gives 4: H/2^s x W/2^s).
        rho_right: the same for the right view.
        bf: (B,), (B, 1, 1, 1) or a number: baseline x focal length in pixels at the
            full width W (disparity = bf * rho).
        target_left: (B, 1, H, W) LiDAR inverse depth 1/Z of the left view; needed when
            ``weights.supervised > 0``.
        mask_left: (B, 1, H, W) bool validity of ``target_left``.
        target_right: (B, 1, H, W) the same for the right view.
        mask_right: (B, 1, H, W) validity of ``target_right``.
        weights: the loss weights, e.g. from :func:`effective_weights`.
        formulas: the census, smoothness and supervision formulas (a recipe's ``formulas``).

    Returns:
        LossTerms with the total and every term (summed over scales and views).

    Raises:
        TypeError, ValueError: bad shapes, or a missing target while the supervised weight
        is non-zero.
    """
    b, _, h, w = check_bchw("left", left, channels=3)
    check_bchw("right", right, channels=3)
    if right.shape != left.shape:
        raise ValueError(f"left and right must have the same shape, got {tuple(left.shape)} and {tuple(right.shape)}")
    _check_predictions(rho_left, rho_right, left)
    bf_full = as_batch_scale("bf", bf, b, rho_left[0])
    targets = _checked_targets(left, target_left, mask_left, target_right, mask_right) if weights.supervised else None
    result: LossTerms | None = None
    if not isinstance(formulas, LossFormulas):
        raise TypeError(f"formulas: expected LossFormulas, got {type(formulas).__name__}")
    for scale, (rl, rr) in enumerate(zip(rho_left, rho_right)):
        size = tuple(rl.shape[-2:])
        if size == (h, w):
            left_s, right_s = left.to(rl.dtype), right.to(rl.dtype)
        else:  # mean of each block, Monodepth's resize_area
            left_s = F.interpolate(left.to(rl.dtype), size=size, mode="area")
            right_s = F.interpolate(right.to(rl.dtype), size=size, mode="area")
        terms = _scale_terms(left_s, right_s, rl, rr, bf_full * (size[1] / w), targets, weights, formulas, scale)
        result = terms if result is None else _add_terms(result, terms)
    assert result is not None  # at least one scale, checked above
    return result
