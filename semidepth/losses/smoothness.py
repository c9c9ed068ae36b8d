"""Edge-aware smoothness of an inverse-depth map (E_smooth).

    E_smooth = mean |d_x rho| exp(-|d_x I|) + mean |d_y rho| exp(-|d_y I|)

with forward differences (d_x f)(y, x) = f(y, x + 1) - f(y, x) (so the x term is a mean
over H x (W-1) pixels and the y term over (H-1) x W), and the image gradient magnitudes
averaged over the colour channels before the exponential, as in Monodepth. Depth may
jump where the image has an edge; elsewhere the map is pushed towards flat.
"""

from __future__ import annotations

import torch
from torch import Tensor

from semidepth.losses.warp import check_bchw, check_same_grid


def edge_aware_smoothness(rho: Tensor, image: Tensor) -> Tensor:
    """Edge-aware first-order smoothness of ``rho`` guided by ``image``.

    Args:
        rho: (B, 1, H, W) inverse depth, H, W >= 2.
        image: (B, C, H, W) the view ``rho`` belongs to, at the same resolution.

    Returns:
        Scalar tensor: mean over H x (W-1) of |d_x rho| exp(-mean_c |d_x I|) plus mean over
        (H-1) x W of |d_y rho| exp(-mean_c |d_y I|).

    Raises:
        TypeError, ValueError: bad dtypes or shapes.
    """
    check_bchw("rho", rho, channels=1)
    check_bchw("image", image)
    check_same_grid("rho", rho, "image", image)
    if min(rho.shape[-2:]) < 2:
        raise ValueError(f"rho: smoothness needs H, W >= 2, got shape {tuple(rho.shape)}")
    image = image.to(rho.dtype)
    rho_dx = (rho[..., :, 1:] - rho[..., :, :-1]).abs()
    rho_dy = (rho[..., 1:, :] - rho[..., :-1, :]).abs()
    img_dx = (image[..., :, 1:] - image[..., :, :-1]).abs().mean(dim=1, keepdim=True)
    img_dy = (image[..., 1:, :] - image[..., :-1, :]).abs().mean(dim=1, keepdim=True)
    return (rho_dx * torch.exp(-img_dx)).mean() + (rho_dy * torch.exp(-img_dy)).mean()
