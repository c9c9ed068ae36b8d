"""The KITTI depth evaluation protocol's constants: the depth range and the crops.

Depth is scored between 1e-3 and 80 m within a crop given as fractions of the image's height
and width: Garg et al.'s (Monodepth, SemiDepth) or Eigen et al.'s. :data:`TRUTH_RANGES`: truth
within the range is scored (the paper's Table 1), or every pixel with truth (monodepth2's
``eigen_benchmark``; only the prediction is clamped). The KB crop (BTS's ``do_kb_crop``) cuts
every input to the bottom-centred 352 x 1216 window (:func:`kb_window`); ``garg_window`` takes
the Garg fractions of that window (AdaBins' ``evaluate.py``), ``garg`` those of the full frame
(BTS's offline eval). Everything that scores depth reads these from here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError, check_choice

MIN_DEPTH_M = 1e-3
MAX_DEPTH_M = 80.0

# (top, bottom, left, right) as fractions of the image's height and width.
GARG_CROP = (0.40810811, 0.99189189, 0.03594771, 0.96405229)
EIGEN_CROP = (0.3324324, 0.91351351, 0.0359477, 0.96405229)
CROP_FRACTIONS: dict[str, tuple[float, float, float, float] | None] = {
    "garg": GARG_CROP,
    "eigen": EIGEN_CROP,
    "none": None,
}
# Crops whose fractions are of the KB window's shape, placed where the window lies.
WINDOW_CROP_FRACTIONS = {"garg_window": GARG_CROP}
CROPS = (*CROP_FRACTIONS, *WINDOW_CROP_FRACTIONS)
DEFAULT_CROP = "garg"
# "depth_range": truth in (min, max) is scored; "positive": every pixel with truth > 0.
TRUTH_RANGES = ("depth_range", "positive")
DEFAULT_TRUTH_RANGE = "depth_range"


KB_HEIGHT, KB_WIDTH = 352, 1216


def kb_window(height: int, width: int) -> tuple[int, int]:
    """``(top, left)`` of the KB window in an image of ``height`` x ``width`` (ValueError if smaller)."""
    if height < KB_HEIGHT or width < KB_WIDTH:
        raise ValueError(f"KB crop: expected an image of at least {KB_WIDTH}x{KB_HEIGHT}, got {width}x{height}")
    return height - KB_HEIGHT, (width - KB_WIDTH) // 2


def check_kb_size(path: str | Path, height: int, width: int) -> None:
    """KittiFormatError naming ``path`` if ``height`` x ``width`` is smaller than the KB window."""
    try:
        kb_window(height, width)
    except ValueError as e:
        raise KittiFormatError(path, str(e)) from None


def kb_mask(height: int, width: int) -> np.ndarray:
    """(height, width) bool: True inside the KB crop's window (:func:`kb_window`)."""
    top, left = kb_window(height, width)
    mask = np.zeros((height, width), dtype=bool)
    mask[top : top + KB_HEIGHT, left : left + KB_WIDTH] = True
    return mask


def kb_paste(window: np.ndarray, height: int, width: int, fill: float) -> np.ndarray:
    """A (352, 1216) window map placed in a (height, width) float32 map of ``fill`` (ValueError on sizes)."""
    if window.shape != (KB_HEIGHT, KB_WIDTH):
        raise ValueError(f"KB window: expected a ({KB_HEIGHT}, {KB_WIDTH}) map, got {window.shape}")
    top, left = kb_window(height, width)
    out = np.full((height, width), fill, dtype=np.float32)
    out[top : top + KB_HEIGHT, left : left + KB_WIDTH] = window
    return out


def kb_cut(image: np.ndarray) -> np.ndarray:
    """(352, 1216, ...) the KB window of an (H, W, ...) image (a view)."""
    top, left = kb_window(*image.shape[:2])
    return image[top : top + KB_HEIGHT, left : left + KB_WIDTH]


def crop_mask(height: int, width: int, crop: str) -> np.ndarray:
    """(height, width) bool, True inside ``crop`` (:data:`CROPS`): rows ``int(top * H)`` to
    ``int(bottom * H)``, ends excluded, columns alike. ValueError: unknown crop, bad size."""
    check_choice("crop", crop, CROPS)
    if height < 1 or width < 1:
        raise ValueError(f"crop_mask: expected a positive image size, got {height} x {width}")
    if crop in WINDOW_CROP_FRACTIONS:
        top, left = kb_window(height, width)
        mask = np.zeros((height, width), dtype=bool)
        mask[top : top + KB_HEIGHT, left : left + KB_WIDTH] = _box(KB_HEIGHT, KB_WIDTH, WINDOW_CROP_FRACTIONS[crop])
        return mask
    fractions = CROP_FRACTIONS[crop]
    return np.ones((height, width), dtype=bool) if fractions is None else _box(height, width, fractions)


def _box(height: int, width: int, fractions: tuple[float, float, float, float]) -> np.ndarray:
    top, bottom, left, right = fractions
    mask = np.zeros((height, width), dtype=bool)
    mask[int(top * height) : int(bottom * height), int(left * width) : int(right * width)] = True
    return mask


def check_depth_range(min_depth: float, max_depth: float, allow_zero: bool = False) -> None:
    """ValueError unless ``0 < min < max`` (``0 <= min`` with ``allow_zero``)."""
    low_ok = min_depth >= 0 if allow_zero else min_depth > 0
    if not (low_ok and min_depth < max_depth):
        bound = "0 <= min < max" if allow_zero else "0 < min < max"
        raise ValueError(f"depth range: expected {bound}, got {min_depth} .. {max_depth}")
