"""Left-right consistency of the two views' inverse-depth maps (E_lr):

    E_lr = mean |rho_l - rho_r(x - bf rho_l)| + mean |rho_r - rho_l(x + bf rho_r)|

``bf``: baseline x focal length in pixels at the maps' width (disparity = bf * rho).
"""

from __future__ import annotations

from torch import Tensor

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
