"""SemiDepth losses: stereo warping, photometric, left-right, LiDAR and smoothness terms."""

from semidepth.losses.photometric import (
    census_distance,
    census_transform,
    census_unflow,
    reconstruction_error,
    ssim,
    to_grey,
)
from semidepth.losses.recipes import PAPER, RECIPES, RELEASED, LossFormulas, Recipe
from semidepth.losses.total import (
    LidarTargets,
    LossTerms,
    LossWeights,
    downsample_target,
    edge_aware_smoothness,
    effective_weights,
    left_right_consistency,
    left_right_consistency_maps,
    masked_inverse_depth_l1,
    released_smoothness,
    sobel_x,
    total_loss,
    upsample_to,
)
from semidepth.losses.warp import reconstruct_left_from_right, reconstruct_right_from_left, warp_horizontal

__all__ = [
    "LidarTargets",
    "LossFormulas",
    "LossTerms",
    "LossWeights",
    "PAPER",
    "RECIPES",
    "RELEASED",
    "Recipe",
    "census_distance",
    "census_transform",
    "census_unflow",
    "downsample_target",
    "edge_aware_smoothness",
    "effective_weights",
    "left_right_consistency",
    "left_right_consistency_maps",
    "masked_inverse_depth_l1",
    "reconstruct_left_from_right",
    "reconstruct_right_from_left",
    "reconstruction_error",
    "released_smoothness",
    "sobel_x",
    "ssim",
    "to_grey",
    "total_loss",
    "upsample_to",
    "warp_horizontal",
]
