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

The KB crop (Lee et al.'s BTS, ``do_kb_crop``; AdaBins, NeWCRFs and their successors use it):
every input is cut to 352 x 1216 pixels, from the bottom (rows ``H - 352`` to ``H``), centred
(columns ``int((W - 1216) / 2)`` on), before inference; the prediction fills that window
only. KITTI's depth-selection frames are this window of the raw frames (:func:`kb_window`).
Where the Garg crop then applies differs: BTS's offline eval pastes the prediction back into
the full frame and takes the Garg crop of the frame (what the crops here do); AdaBins'
``evaluate.py`` and BTS-derived dataloaders' online eval take the Garg fractions of the
window's shape (for 375 x 1242: rows 166-372 and columns 56-1185 of the frame, not 153-371
and 44-1197).

Every part of both packages that scores depth (``semidepth evaluate``, the trainer's
validation, ``kittiprep audit-occlusions``, ``semidepth predict``'s depth cap) reads them
from here; the named protocols made of them are :mod:`semidepth.evaluation.protocol`'s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError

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
# Crops whose fractions are of the KB window's shape, placed where the window lies (AdaBins'
# evaluate.py, BTS-derived dataloaders' online eval: the truth cut to the window, then cropped).
WINDOW_CROP_FRACTIONS = {"garg_window": GARG_CROP}
CROPS = (*CROP_FRACTIONS, *WINDOW_CROP_FRACTIONS)
DEFAULT_CROP = "garg"
# "depth_range": truth in (min, max) is scored; "positive": every pixel with truth > 0.
TRUTH_RANGES = ("depth_range", "positive")
DEFAULT_TRUTH_RANGE = "depth_range"


KB_HEIGHT, KB_WIDTH = 352, 1216


def kb_window(height: int, width: int) -> tuple[int, int]:
    """``(top, left)`` of the KB crop's 352 x 1216 window in an image of ``height`` x ``width``.

    Raises:
        ValueError: an image smaller than the window.
    """
    if height < KB_HEIGHT or width < KB_WIDTH:
        raise ValueError(f"KB crop: expected an image of at least {KB_WIDTH}x{KB_HEIGHT}, got {width}x{height}")
    return height - KB_HEIGHT, (width - KB_WIDTH) // 2


def check_kb_size(path: str | Path, height: int, width: int) -> None:
    """Refuse a file (an image, a truth map) too small for the KB window, naming it.

    Raises:
        KittiFormatError: ``height`` x ``width`` is smaller than the window (:func:`kb_window`).
    """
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
    """A (352, 1216) map of the KB window placed in a (height, width) map filled with ``fill``
    elsewhere (float32).

    Raises:
        ValueError: ``window`` is not 352 x 1216, or the image is smaller than the window.
    """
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
    """The pixels a crop keeps.

    Args:
        height, width: the image's size (> 0).
        crop: ``"garg"``, ``"eigen"``, ``"none"``, or ``"garg_window"`` (the Garg fractions
            of the KB window's 352 x 1216, offset by the window's corner, :func:`kb_window`).

    Returns:
        (height, width) bool, True inside the crop (rows ``int(top * H)`` to
        ``int(bottom * H)``, columns ``int(left * W)`` to ``int(right * W)``, ends excluded).

    Raises:
        ValueError: an unknown crop, a size that is not positive, or (a window's crop) an
            image smaller than the window.
    """
    if crop not in CROPS:
        raise ValueError(f"crop: expected one of {CROPS}, got {crop!r}")
    if height < 1 or width < 1:
        raise ValueError(f"crop_mask: expected a positive image size, got {height} x {width}")
    if crop in WINDOW_CROP_FRACTIONS:
        row, col = kb_window(height, width)
        mask = np.zeros((height, width), dtype=bool)
        window = mask[row : row + KB_HEIGHT, col : col + KB_WIDTH]
        top, bottom, left, right = WINDOW_CROP_FRACTIONS[crop]
        window[int(top * KB_HEIGHT) : int(bottom * KB_HEIGHT), int(left * KB_WIDTH) : int(right * KB_WIDTH)] = True
        return mask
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
