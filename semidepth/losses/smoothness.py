"""Edge-aware smoothness of an inverse-depth map (E_smooth): ``paper`` (:func:`edge_aware_smoothness`,
forward differences, Monodepth's weights) or ``released`` (:func:`released_smoothness`, the
authors' code: Sobel, / 2^s, and no y term, through a list-indexing slip that is reproduced so
that the option trains what that code trained).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from semidepth.losses.warp import check_bchw, check_same_grid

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
