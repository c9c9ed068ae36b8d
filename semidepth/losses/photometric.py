"""Photometric comparison of an image with its reconstruction: SSIM, census, and their blend.

All maps are per pixel. Both SSIM and the census transform look at 3x3 windows; with
``padding="reflect"`` (the default) the images are first reflection-padded by one
pixel so that the maps keep the input size H x W and can be summed pixel by pixel with
the L1 term (a border pixel's window mirrors its interior neighbours). With
``padding="valid"`` only complete windows are used and the maps are (H-2) x (W-2), as in
Monodepth's SSIM.

SSIM follows Monodepth (Godard et al. 2017): 3x3 mean pooling for the local means,
(co)variances E[xy] - E[x]E[y], C1 = 0.01^2, C2 = 0.03^2, computed per channel.

The census term is the soft ternary census transform of UnFlow (Meister et al. 2018):
the image is turned grey (ITU-R 601 luma for 3 channels) and scaled to grey levels
(x 255, as UnFlow works on 0-255 intensities), each of the 8 neighbours q of a pixel p
gives t = (I(q) - I(p)) / sqrt(0.81 + (I(q) - I(p))^2), and two images are compared
by sum_q D^2 / (0.1 + D^2) with D = t1 - t2, a soft Hamming distance. Two normalisations
(``census`` of :func:`reconstruction_error`, an ingredient of the recipes in
:mod:`semidepth.losses.recipes`):

- ``mean`` (recipe ``paper``): the sum divided by 8, so the census distance lies in
  [0, 1) like the other two terms.
- ``unflow`` (recipe ``released``): the authors' released code, which uses UnFlow's
  ternary loss: the sum over the 8 neighbours, then a generalised Charbonnier
  ``(x^2 + 0.001^2)^0.45``, and a 1-pixel border set to 0 (masked, but still counted in the
  mean over the image, as UnFlow divides by all pixels). On the same images this is
  6.6-7.0x larger than ``mean``, and it dominates the released photometric loss (0.150
  for 0.08 census against 0.036 for 0.85 DSSIM at the true depth). UnFlow greys with
  TF's weights (0.2989, 0.5870, 0.1140) and zero-pads; we keep ITU-R 601 (0.299, 0.587,
  0.114) and reflection padding, which differ from it by < 1e-3 of a grey level and,
  with the border masked, not at all in padding.
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor

from semidepth.losses.recipes import CENSUS, PAPER
from semidepth.losses.warp import check_bchw

Padding = Literal["reflect", "valid"]
SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2
_LUMA = (0.299, 0.587, 0.114)
# UnFlow's generalised Charbonnier (x^2 + eps^2)^alpha on the summed soft Hamming distance.
UNFLOW_EPS = 0.001
UNFLOW_ALPHA = 0.45
# (dy, dx) of the 8 neighbours in a 3x3 window, row by row, centre left out.
_NEIGHBOURS = tuple((dy, dx) for dy in range(3) for dx in range(3) if (dy, dx) != (1, 1))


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
    """Check two (B, C, H, W) tensors and raise a ValueError unless they have the same shape."""
    check_bchw(name_a, a)
    check_bchw(name_b, b)
    if a.shape != b.shape:
        raise ValueError(f"{name_a} and {name_b} must have the same shape, got {tuple(a.shape)} and {tuple(b.shape)}")


def ssim(x: Tensor, y: Tensor, padding: Padding = "reflect") -> Tensor:
    """Structural similarity of two images over 3x3 windows, per pixel and channel.

    Args:
        x: (B, C, H, W) first image, H, W >= 3.
        y: (B, C, H, W) second image.
        padding: ``"reflect"`` (output H x W) or ``"valid"`` (output (H-2) x (W-2)).

    Returns:
        (B, C, H, W) or (B, C, H-2, W-2) SSIM map; 1 where the windows are identical.

    Raises:
        TypeError, ValueError: bad dtypes or shapes, or an unknown ``padding``.
    """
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
    """Grey version of an image: ITU-R 601 luma for 3 channels, the channel mean otherwise.

    Args:
        image: (B, C, H, W).

    Returns:
        (B, 1, H, W).
    """
    check_bchw("image", image)
    if image.shape[1] == 3:
        weights = torch.tensor(_LUMA, dtype=image.dtype, device=image.device).view(1, 3, 1, 1)
        return (image * weights).sum(dim=1, keepdim=True)
    return image.mean(dim=1, keepdim=True)


def _census_transform_padded(grey: Tensor, out_h: int, out_w: int) -> Tensor:
    """Soft ternary signature (B, 8, out_h, out_w) of an already padded grey image."""
    centre = grey[..., 1 : 1 + out_h, 1 : 1 + out_w]
    diffs = torch.cat([grey[..., dy : dy + out_h, dx : dx + out_w] for dy, dx in _NEIGHBOURS], dim=1) - centre
    return diffs / torch.sqrt(0.81 + diffs * diffs)


def census_transform(image: Tensor, padding: Padding = "reflect", intensity_scale: float = 255.0) -> Tensor:
    """Soft ternary census transform over 3x3 windows (UnFlow).

    Args:
        image: (B, C, H, W) image with values in [0, 1], H, W >= 3.
        padding: ``"reflect"`` (output H x W) or ``"valid"`` (output (H-2) x (W-2)).
        intensity_scale: grey-level scale applied before the transform (255: UnFlow's).

    Returns:
        (B, 8, H', W') with t = diff / sqrt(0.81 + diff^2) in (-1, 1) for each neighbour,
        neighbours ordered row by row (top-left first, centre skipped).
    """
    grey = _pad3("image", to_grey(image) * intensity_scale, padding)
    h, w = grey.shape[-2] - 2, grey.shape[-1] - 2
    return _census_transform_padded(grey, h, w)


def census_distance(x: Tensor, y: Tensor, padding: Padding = "reflect", intensity_scale: float = 255.0) -> Tensor:
    """Soft Hamming distance of the census transforms of two images, per pixel.

    Args:
        x: (B, C, H, W) first image, values in [0, 1].
        y: (B, C, H, W) second image.
        padding: ``"reflect"`` (output H x W) or ``"valid"`` (output (H-2) x (W-2)).
        intensity_scale: grey-level scale, see :func:`census_transform`.

    Returns:
        (B, 1, H', W') mean over the 8 neighbours of D^2 / (0.1 + D^2), D = t_x - t_y;
        0 for identical windows, below 1 always.
    """
    _check_same_shape("x", x, "y", y)
    diff = census_transform(x, padding, intensity_scale) - census_transform(y, padding, intensity_scale)
    d2 = diff * diff
    return (d2 / (0.1 + d2)).mean(dim=1, keepdim=True)


def census_unflow(x: Tensor, y: Tensor, intensity_scale: float = 255.0) -> Tensor:
    """UnFlow's ternary census loss per pixel, as the released SemiDepth code uses it.

    Args:
        x: (B, C, H, W) first image, values in [0, 1], H, W >= 3.
        y: (B, C, H, W) second image.
        intensity_scale: grey-level scale, see :func:`census_transform`.

    Returns:
        (B, 1, H, W): ``(d^2 + 0.001^2)^0.45`` with d = sum over the 8 neighbours of
        D^2 / (0.1 + D^2), D = t_x - t_y; 0 on the 1-pixel border (and no gradient there).
        Its mean over the image is UnFlow's ``ternary_loss`` with an all-ones mask.
    """
    _check_same_shape("x", x, "y", y)
    diff = census_transform(x, "reflect", intensity_scale) - census_transform(y, "reflect", intensity_scale)
    d2 = diff * diff
    hamming = (d2 / (0.1 + d2)).sum(dim=1, keepdim=True)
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
    """Per-pixel photometric error a1 (1 - SSIM) / 2 + a2 |I - I~| + a3 census(I, I~).

    SSIM and census use reflection padding so that every term is H x W; the SSIM and
    L1 terms are averaged over channels, and (1 - SSIM) / 2 is clipped to [0, 1] as in
    Monodepth. A term whose weight is 0 is not computed.

    Args:
        image: (B, C, H, W) the observed view, values in [0, 1].
        reconstruction: (B, C, H, W) its reconstruction from the other view.
        ssim_weight: a1.
        l1_weight: a2.
        census_weight: a3 (a training run's a1-a3 are its
            :class:`~semidepth.losses.total.LossWeights`, :meth:`~semidepth.losses.total.LossWeights.photometric`).
        census: the census normalisation, ``"mean"`` (:func:`census_distance`) or
            ``"unflow"`` (:func:`census_unflow`); default: the ``paper`` recipe's.

    Returns:
        (B, 1, H, W) the error map.
    """
    if census not in CENSUS:
        raise ValueError(f"census: expected one of {CENSUS}, got {census!r}")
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
