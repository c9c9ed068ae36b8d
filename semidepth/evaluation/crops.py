"""Evaluation crops used on KITTI (fractions of the ground truth's height and width)."""

from __future__ import annotations

import numpy as np

# Garg et al. (ECCV 2016); used by Monodepth, SemiDepth and most stereo-trained work.
GARG = (0.40810811, 0.99189189, 0.03594771, 0.96405229)
# Eigen et al. (NIPS 2014).
EIGEN = (0.3324324, 0.91351351, 0.0359477, 0.96405229)
CROPS = ("garg", "eigen", "none")


def crop_mask(height: int, width: int, crop: str) -> np.ndarray:
    """(H, W) bool mask of the pixels evaluated under ``crop`` (``garg``, ``eigen`` or ``none``)."""
    if crop not in CROPS:
        raise ValueError(f"crop: expected one of {CROPS}, got {crop!r}")
    mask = np.zeros((height, width), dtype=bool)
    if crop == "none":
        mask[:] = True
        return mask
    top, bottom, left, right = GARG if crop == "garg" else EIGEN
    mask[int(top * height) : int(bottom * height), int(left * width) : int(right * width)] = True
    return mask
