"""Photometric comparison of an image with its reconstruction: SSIM, census, their blend.

Maps are per pixel over 3x3 windows: ``padding="reflect"`` keeps H x W (to be summed with
the L1 term), ``"valid"`` gives (H-2) x (W-2), as Monodepth's SSIM. SSIM is Monodepth's
(3x3 means, C1 = 0.01^2, C2 = 0.03^2, per channel). The census is UnFlow's soft ternary
transform of the grey image (ITU-R 601 luma, x 255): ``t = D / sqrt(0.81 + D^2)`` per
neighbour, compared by ``D^2 / (0.1 + D^2)``, with two normalisations: ``mean`` (recipe
``paper``: over the 8 neighbours, in [0, 1)) and ``unflow`` (recipe ``released``: summed, a
Charbonnier ``(x^2 + 0.001^2)^0.45``, a 1-pixel border set to 0 but counted in the mean;
6.6-7x larger). UnFlow greys with TF's weights and zero-pads; the difference is < 1e-3 grey
level and, with the border masked, none from the padding.
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor

from kitbase.errors import check_choice
from semidepth.losses.recipes import CENSUS, PAPER
from semidepth.losses.warp import check_bchw

Padding = Literal["reflect", "valid"]
SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2
_LUMA = (0.299, 0.587, 0.114)
UNFLOW_EPS = 0.001
UNFLOW_ALPHA = 0.45
_NEIGHBOURS = tuple((dy, dx) for dy in range(3) for dx in range(3) if (dy, dx) != (1, 1))  # row by row


def _pad3(name: str, x: Tensor, padding: Padding) -> Tensor:
    """Check a (B, C, H, W) image with H, W >= 3 and pad it for 3x3 windows."""
    check_bchw(name, x)
    if min(x.shape[-2:]) < 3:
        raise ValueError(f"{name}: 3x3 windows need H, W >= 3, got shape {tuple(x.shape)}")
    if padding == "reflect":
        return F.pad(x, (1, 1, 1, 1), mode="reflect")
    if padding == "valid":
        return x
    raise ValueError(f"padding: expected 'reflect' or 'valid', got {padding!r}")


def _check_same_shape(name_a: str, a: Tensor, name_b: str, b: Tensor) -> None:
    check_bchw(name_a, a)
    check_bchw(name_b, b)
    if a.shape != b.shape:
        raise ValueError(f"{name_a} and {name_b} must have the same shape, got {tuple(a.shape)} and {tuple(b.shape)}")


def ssim(x: Tensor, y: Tensor, padding: Padding = "reflect") -> Tensor:
    """(B, C, H', W') SSIM of two (B, C, H, W) images (1 where the windows are identical)."""
    _check_same_shape("x", x, "y", y)
    x, y = _pad3("x", x, padding), _pad3("y", y, padding)
    mu_x = F.avg_pool2d(x, 3, stride=1)
    mu_y = F.avg_pool2d(y, 3, stride=1)
    sigma_x = F.avg_pool2d(x * x, 3, stride=1) - mu_x * mu_x
    sigma_y = F.avg_pool2d(y * y, 3, stride=1) - mu_y * mu_y
    sigma_xy = F.avg_pool2d(x * y, 3, stride=1) - mu_x * mu_y
    numerator = (2 * mu_x * mu_y + SSIM_C1) * (2 * sigma_xy + SSIM_C2)
    denominator = (mu_x * mu_x + mu_y * mu_y + SSIM_C1) * (sigma_x + sigma_y + SSIM_C2)
    return numerator / denominator


def to_grey(image: Tensor) -> Tensor:
    """(B, 1, H, W): ITU-R 601 luma of 3 channels, the channel mean of any other count."""
    check_bchw("image", image)
    if image.shape[1] == 3:
        weights = torch.tensor(_LUMA, dtype=image.dtype, device=image.device).view(1, 3, 1, 1)
        return (image * weights).sum(dim=1, keepdim=True)
    return image.mean(dim=1, keepdim=True)


def census_transform(image: Tensor, padding: Padding = "reflect", intensity_scale: float = 255.0) -> Tensor:
    """(B, 8, H', W'): ``t`` in (-1, 1) per neighbour (row by row, centre skipped) of a
    (B, C, H, W) image in [0, 1], greyed and scaled by ``intensity_scale``."""
    grey = _pad3("image", to_grey(image) * intensity_scale, padding)
    h, w = grey.shape[-2] - 2, grey.shape[-1] - 2
    diffs = torch.cat([grey[..., dy : dy + h, dx : dx + w] for dy, dx in _NEIGHBOURS], dim=1)
    diffs = diffs - grey[..., 1 : 1 + h, 1 : 1 + w]
    return diffs / torch.sqrt(0.81 + diffs * diffs)


def _hamming(x: Tensor, y: Tensor, padding: Padding, intensity_scale: float) -> Tensor:
    """(B, 8, H', W') soft Hamming distances of the two images' census transforms."""
    _check_same_shape("x", x, "y", y)
    diff = census_transform(x, padding, intensity_scale) - census_transform(y, padding, intensity_scale)
    d2 = diff * diff
    return d2 / (0.1 + d2)


def census_distance(x: Tensor, y: Tensor, padding: Padding = "reflect", intensity_scale: float = 255.0) -> Tensor:
    """(B, 1, H', W') census distance ``mean``: 0 for identical windows, below 1 always."""
    return _hamming(x, y, padding, intensity_scale).mean(dim=1, keepdim=True)


def census_unflow(x: Tensor, y: Tensor, intensity_scale: float = 255.0) -> Tensor:
    """(B, 1, H, W) census ``unflow`` (UnFlow's ``ternary_loss`` per pixel, 0 and no gradient on the border)."""
    hamming = _hamming(x, y, "reflect", intensity_scale).sum(dim=1, keepdim=True)
    charbonnier = (hamming * hamming + UNFLOW_EPS**2) ** UNFLOW_ALPHA
    return F.pad(charbonnier[..., 1:-1, 1:-1], (1, 1, 1, 1))


def reconstruction_error(
    image: Tensor,
    reconstruction: Tensor,
    ssim_weight: float,
    l1_weight: float,
    census_weight: float,
    census: str = PAPER.formulas.census,
) -> Tensor:
    """(B, 1, H, W): a1 clip((1 - SSIM) / 2, 0, 1) + a2 |I - I~| + a3 census(I, I~) of two
    (B, C, H, W) images in [0, 1], SSIM and L1 averaged over channels (Monodepth); a term
    of weight 0 is not computed. ``census``: ``mean`` or ``unflow``."""
    check_choice("census", census, CENSUS)
    _check_same_shape("image", image, "reconstruction", reconstruction)
    error = image.new_zeros((image.shape[0], 1, *image.shape[-2:]))
    if ssim_weight:
        dssim = ((1.0 - ssim(image, reconstruction)) / 2.0).clamp(0.0, 1.0)
        error = error + ssim_weight * dssim.mean(dim=1, keepdim=True)
    if l1_weight:
        error = error + l1_weight * (image - reconstruction).abs().mean(dim=1, keepdim=True)
    if census_weight:
        census_map = census_distance if census == "mean" else census_unflow
        error = error + census_weight * census_map(image, reconstruction)
    return error
