"""The KITTI depth evaluation protocol's constants: the depth range and the crops.

The field scores depth between 1e-3 m and 80 m (truth outside that range is not scored,
predictions are clamped to it) within a crop of the image given as fractions of its
height and width:

- Garg et al. (ECCV 2016), used by Monodepth, SemiDepth and most stereo-trained work:
  rows 0.40810811-0.99189189, columns 0.03594771-0.96405229;
- Eigen et al. (NIPS 2014): rows 0.3324324-0.91351351, columns 0.0359477-0.96405229.

Which truth pixels count is the protocol's too (:data:`TRUTH_RANGES`): those with truth
inside the depth range (Monodepth's and monodepth2's ``eigen``, the SemiDepth paper's
Table 1), or every pixel with truth (monodepth2's ``eigen_benchmark`` on the annotated
maps, which reach past 80 m; only the prediction is clamped there).

Every part of both packages that scores depth (``semidepth evaluate``, the trainer's
validation, ``kittiprep audit-occlusions``, ``semidepth predict``'s depth cap) reads them
from here.
"""

from __future__ import annotations

import numpy as np

MIN_DEPTH_M = 1e-3
MAX_DEPTH_M = 80.0

# (top, bottom, left, right) as fractions of the image's height and width.
GARG_CROP = (0.40810811, 0.99189189, 0.03594771, 0.96405229)
EIGEN_CROP = (0.3324324, 0.91351351, 0.0359477, 0.96405229)
CROP_FRACTIONS: dict[str, tuple[float, float, float, float] | None] = {"garg": GARG_CROP, "eigen": EIGEN_CROP, "none": None}
CROPS = tuple(CROP_FRACTIONS)
DEFAULT_CROP = "garg"
# "depth_range": truth in (min, max) is scored; "positive": every pixel with truth > 0.
TRUTH_RANGES = ("depth_range", "positive")
DEFAULT_TRUTH_RANGE = "depth_range"


def crop_mask(height: int, width: int, crop: str) -> np.ndarray:
    """The pixels a crop keeps.

    Args:
        height, width: the image's size (> 0).
        crop: ``"garg"``, ``"eigen"`` or ``"none"``.

    Returns:
        (height, width) bool, True inside the crop (rows ``int(top * H)`` to
        ``int(bottom * H)``, columns ``int(left * W)`` to ``int(right * W)``, ends excluded).

    Raises:
        ValueError: an unknown crop, or a size that is not positive.
    """
    if crop not in CROP_FRACTIONS:
        raise ValueError(f"crop: expected one of {CROPS}, got {crop!r}")
    if height < 1 or width < 1:
        raise ValueError(f"crop_mask: expected a positive image size, got {height} x {width}")
    fractions = CROP_FRACTIONS[crop]
    if fractions is None:
        return np.ones((height, width), dtype=bool)
    top, bottom, left, right = fractions
    mask = np.zeros((height, width), dtype=bool)
    mask[int(top * height) : int(bottom * height), int(left * width) : int(right * width)] = True
    return mask


def check_depth_range(min_depth: float, max_depth: float, allow_zero: bool = False) -> None:
    """Refuse a depth range that is not ``0 < min < max`` (``0 <= min`` with ``allow_zero``).

    Raises:
        ValueError: says the range expected and the one given.
    """
    low_ok = min_depth >= 0 if allow_zero else min_depth > 0
    if not (low_ok and min_depth < max_depth):
        bound = "0 <= min < max" if allow_zero else "0 < min < max"
        raise ValueError(f"depth range: expected {bound}, got {min_depth} .. {max_depth}")
