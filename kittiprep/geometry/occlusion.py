"""Annotation-free flagging of occlusion artifacts in projected raw LiDAR maps.

The LiDAR sits 0.27 m behind and 0.08 m above the cameras, so it sees surfaces that
the camera cannot: behind a pole or a car edge, far points project among near ones.
A point is flagged when a point within a ``k x k`` neighbourhood of its pixel is
nearer by more than ``threshold`` (metres, plus a fraction of the depth). The
defaults are chosen by measurement in ``kittiprep audit-occlusions`` (see README).
"""

from __future__ import annotations

import cv2
import numpy as np

# Chosen by bench/occlusion_filter.py: the best worst case of precision and recall on
# the synthetic truth and on the real sample frame (see the README table).
DEFAULT_KERNEL = 5
DEFAULT_THRESHOLD = 0.3
DEFAULT_RELATIVE = 0.05


def neighbourhood_min_depth(depth: np.ndarray, kernel: int) -> np.ndarray:
    """(H, W) minimum valid depth in each ``kernel x kernel`` window (inf where none)."""
    if kernel < 1 or kernel % 2 == 0:
        raise ValueError(f"kernel: expected an odd size >= 1, got {kernel}")
    filled = np.where(depth > 0, depth, np.inf).astype(np.float32)
    return cv2.erode(filled, np.ones((kernel, kernel), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=np.inf)


def flag_occluded(depth: np.ndarray, kernel: int = DEFAULT_KERNEL, threshold: float = DEFAULT_THRESHOLD, relative: float = DEFAULT_RELATIVE) -> np.ndarray:
    """Flag the pixels of a sparse depth map that look occluded from the camera.

    Args:
        depth: (H, W) float depth in metres, 0 = empty.
        kernel: odd window size in pixels.
        threshold, relative: flagged when ``depth - min_neighbour > threshold + relative * depth``.

    Returns:
        (H, W) bool, True at valid pixels flagged as occlusion artifacts.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth: expected (H, W), got shape {depth.shape}")
    nearest = neighbourhood_min_depth(depth, kernel)
    valid = depth > 0
    return valid & (depth - nearest > threshold + relative * depth)


def filter_occluded(depth: np.ndarray, kernel: int = DEFAULT_KERNEL, threshold: float = DEFAULT_THRESHOLD, relative: float = DEFAULT_RELATIVE) -> np.ndarray:
    """A copy of ``depth`` with the flagged pixels emptied (the ``filtered`` target source)."""
    out = np.array(depth, dtype=np.float32, copy=True)
    out[flag_occluded(depth, kernel, threshold, relative)] = 0.0
    return out
