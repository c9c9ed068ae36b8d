"""Edge-aware smoothness of an inverse-depth map (E_smooth), two formulas.

``paper`` (recipe ``paper``; :func:`edge_aware_smoothness`), the paper's formula:

    E_smooth = mean |d_x rho| exp(-|d_x I|) + mean |d_y rho| exp(-|d_y I|)

with forward differences (d_x f)(y, x) = f(y, x + 1) - f(y, x) (so the x term is a mean
over H x (W-1) pixels and the y term over (H-1) x W), and the image gradient magnitudes
averaged over the colour channels before the exponential, as in Monodepth. Depth may
jump where the image has an edge; elsewhere the map is pushed towards flat. The same
value at every scale.

``released`` (recipe ``released``; :func:`released_smoothness`), what the authors'
released code computes (Monodepth's ``get_disparity_smoothness`` with its
``do_gradient_fix``):

    E_smooth(s) = mean |S_x rho| exp(-|S_x (sum_c I_c)|) / 2^s

with S_x the 3x3 Sobel filter [[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]] applied as a
cross-correlation with zero padding (TF ``conv2d`` 'SAME'), so the output is H x W and
border pixels see zeros beyond the image; the colour image is filtered with the kernel
tiled over its 3 channels into one output, i.e. the Sobel of the channel sum. **The y
term is missing, and that is a slip, not a choice**: the code builds the list
``smoothness_x + smoothness_y`` (8 entries: x of scales 0-3, then y of scales 0-3) and
then takes entries 0-3 for the loss of scales 0-3, which are the x terms of every scale;
the y gradients are computed and never used. We reproduce it, because the option exists
to train what the released code trained.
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
    """Edge-aware first-order smoothness of ``rho`` guided by ``image`` (the paper's formula).

    Args:
        rho: (B, 1, H, W) inverse depth, H, W >= 2.
        image: (B, C, H, W) the view ``rho`` belongs to, at the same resolution.

    Returns:
        Scalar tensor: mean over H x (W-1) of |d_x rho| exp(-mean_c |d_x I|) plus mean over
        (H-1) x W of |d_y rho| exp(-mean_c |d_y I|).

    Raises:
        TypeError, ValueError: bad dtypes or shapes.
    """
    image = _check_pair(rho, image, 2)
    rho_dx = (rho[..., :, 1:] - rho[..., :, :-1]).abs()
    rho_dy = (rho[..., 1:, :] - rho[..., :-1, :]).abs()
    img_dx = (image[..., :, 1:] - image[..., :, :-1]).abs().mean(dim=1, keepdim=True)
    img_dy = (image[..., 1:, :] - image[..., :-1, :]).abs().mean(dim=1, keepdim=True)
    return (rho_dx * torch.exp(-img_dx)).mean() + (rho_dy * torch.exp(-img_dy)).mean()


def sobel_x(x: Tensor) -> Tensor:
    """Horizontal 3x3 Sobel response of the channel sum, zero padding (TF ``conv2d`` 'SAME').

    Args:
        x: (B, C, H, W).

    Returns:
        (B, 1, H, W): sum_c of (x_c(y-1, x+1) - x_c(y-1, x-1)) + 2 (x_c(y, x+1) - x_c(y, x-1))
        + (x_c(y+1, x+1) - x_c(y+1, x-1)), with zeros outside the image.
    """
    check_bchw("x", x)
    kernel = torch.tensor(SOBEL_X, dtype=x.dtype, device=x.device).view(1, 1, 3, 3)
    return F.conv2d(x.sum(dim=1, keepdim=True), kernel, padding=1)


def released_smoothness(rho: Tensor, image: Tensor, scale: int) -> Tensor:
    """The released code's smoothness of one scale: Sobel, x term only (its slip), / 2^scale.

    Args:
        rho: (B, 1, H, W) inverse depth of the scale.
        image: (B, C, H, W) the view at the same resolution.
        scale: s, the scale's index (0 = full resolution).

    Returns:
        Scalar tensor: mean over H x W of |S_x rho| exp(-|S_x sum_c I_c|), divided by 2^s.

    Raises:
        TypeError, ValueError: bad dtypes or shapes, or a negative scale.
    """
    image = _check_pair(rho, image, 1)
    if isinstance(scale, bool) or not isinstance(scale, int) or scale < 0:
        raise ValueError(f"scale: expected an int >= 0, got {scale!r}")
    weight = torch.exp(-sobel_x(image).abs())
    return (sobel_x(rho).abs() * weight).mean() / 2**scale
