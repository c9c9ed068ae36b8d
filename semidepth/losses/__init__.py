"""SemiDepth losses: stereo warping, photometric, left-right, LiDAR and smoothness terms."""

from semidepth.losses.consistency import left_right_consistency, left_right_consistency_maps
from semidepth.losses.photometric import census_distance, census_transform, reconstruction_error, ssim, to_grey
from semidepth.losses.smoothness import edge_aware_smoothness
from semidepth.losses.supervised import masked_inverse_depth_l1, upsample_to
from semidepth.losses.total import LossTerms, LossWeights, effective_weights, total_loss
from semidepth.losses.warp import reconstruct_left_from_right, reconstruct_right_from_left, warp_horizontal

__all__ = [
    "LossTerms",
    "LossWeights",
    "census_distance",
    "census_transform",
    "edge_aware_smoothness",
    "effective_weights",
    "left_right_consistency",
    "left_right_consistency_maps",
    "masked_inverse_depth_l1",
    "reconstruct_left_from_right",
    "reconstruct_right_from_left",
    "reconstruction_error",
    "ssim",
    "to_grey",
    "total_loss",
    "upsample_to",
    "warp_horizontal",
]
