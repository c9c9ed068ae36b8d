"""Left-right consistency of the two views' inverse-depth maps (E_lr).

Each view's network output is an inverse depth rho (1/m). With ``bf`` = baseline x focal
length in pixels at the map's width, the disparity of a pixel is ``d = bf * rho``. The
right map warped into the left view by the left disparities must agree with the left
map, and the other way round:

    E_lr = mean |rho_l - rho_r(x - bf rho_l)| + mean |rho_r - rho_l(x + bf rho_r)|

(see :mod:`semidepth.losses.warp` for the sampling convention). ``bf`` scales with the
image width: at a scale of width W_s it is ``bf_full * W_s / W_full``.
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
    """Per-pixel left-right inconsistency of two inverse-depth maps.

    Args:
        rho_left: (B, 1, H, W) inverse depth of the left view (1/m).
        rho_right: (B, 1, H, W) inverse depth of the right view (1/m).
        bf: (B,), (B, 1, 1, 1) or a number: baseline x focal length in pixels at width W
            (so that disparity in pixels = bf * rho).

    Returns:
        ``(err_left, err_right)``, each (B, 1, H, W):
        ``|rho_l - rho_r(x - bf rho_l)|`` and ``|rho_r - rho_l(x + bf rho_r)|``.

    Raises:
        TypeError, ValueError: bad dtypes or shapes.
    """
    b, _, _, _ = check_bchw("rho_left", rho_left, channels=1)
    check_bchw("rho_right", rho_right, channels=1)
    check_same_grid("rho_left", rho_left, "rho_right", rho_right)
    scale = as_batch_scale("bf", bf, b, rho_left)
    right_in_left = reconstruct_left_from_right(rho_right, scale * rho_left)
    left_in_right = reconstruct_right_from_left(rho_left, scale * rho_right)
    return (rho_left - right_in_left).abs(), (rho_right - left_in_right).abs()


def left_right_consistency(rho_left: Tensor, rho_right: Tensor, bf: Tensor | float) -> Tensor:
    """E_lr: the mean left-right inconsistency of both views, summed over the views.

    Args:
        rho_left: (B, 1, H, W) inverse depth of the left view (1/m).
        rho_right: (B, 1, H, W) inverse depth of the right view (1/m).
        bf: (B,), (B, 1, 1, 1) or a number: baseline x focal length in pixels at width W.

    Returns:
        Scalar tensor ``mean(err_left) + mean(err_right)``, see
        :func:`left_right_consistency_maps`.
    """
    err_left, err_right = left_right_consistency_maps(rho_left, rho_right, bf)
    return err_left.mean() + err_right.mean()
