"""Where stereo matching succeeds: the mask that KITTI's annotated maps inherit.

KITTI's maps lack what stereo cannot match (the sky, regions seen by one camera only, textureless
and reflective surfaces). Knowing the true disparity, a pixel counts as matched when its window
correlates with the other image's at the true disparity (zero-mean NCC of the written 8-bit
images) and the other camera sees the same surface there.
"""

from __future__ import annotations

import cv2
import numpy as np

# Correlation window (px): SGM's support is larger than its census window; 15 px makes the
# synthetic road match with scattered holes, as KITTI's road does.
WINDOW = 15
# Texture of std s under noise sigma correlates about s^2 / (s^2 + sigma^2) at the true
# disparity: 0.55 is ~1.1 sigma, below which a match would not survive SGM's checks.
MIN_ZNCC = 0.55
VISIBLE_REL_TOL = 0.03  # the other camera's depth at the match within 3%: same surface


def grey(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB or (H, W) -> (H, W) float32 luminance."""
    image = image.astype(np.float32)
    return image @ np.array([0.299, 0.587, 0.114], dtype=np.float32) if image.ndim == 3 else image


def matchable(image, other, depth, other_depth, focal_baseline: float, direction: int) -> np.ndarray:
    """(H, W) bool: the pixels of ``image`` that stereo matching against ``other`` (both (H, W[, 3])
    uint8) would recover, given both true depths (H, W) (0: sky); disparity = ``focal_baseline``
    (px m) / depth; ``direction`` -1 when ``other`` is to the right (column u is at u - d there), else +1."""
    if image.shape[:2] != depth.shape or other.shape[:2] != depth.shape or other_depth.shape != depth.shape:
        got = f"{image.shape}, {other.shape}, {depth.shape}, {other_depth.shape}"
        raise ValueError(f"images and depths: expected one (H, W), got {got}")
    if direction not in (-1, 1):
        raise ValueError(f"direction: expected -1 or +1, got {direction}")
    height, width = depth.shape
    valid = depth > 0
    disparity = np.where(valid, focal_baseline / np.where(valid, depth, 1.0), 0.0).astype(np.float32)
    u, v = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    u_other = u + direction * disparity
    half = WINDOW // 2
    inside = (u_other >= half) & (u_other <= width - 1 - half) & (u >= half) & (u <= width - 1 - half)
    inside[:half], inside[height - half :] = False, False
    col = np.clip(np.rint(u_other).astype(np.int64), 0, width - 1)
    seen = np.abs(other_depth[v.astype(np.int64), col] - depth) <= VISIBLE_REL_TOL * depth
    # Correlate over the part of the window that the other camera sees too: what it cannot
    # see (the background beside a near object) is no evidence against the match.
    weight = (valid & seen).astype(np.float32)
    a = grey(image)
    b = cv2.remap(grey(other), u_other, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    box = lambda x: cv2.boxFilter(x, -1, (WINDOW, WINDOW), normalize=True, borderType=cv2.BORDER_REFLECT)  # noqa: E731
    w = np.maximum(box(weight), 1e-6)
    wa, wb = weight * a, weight * b
    mean_a, mean_b = box(wa) / w, box(wb) / w
    var_a = np.maximum(box(wa * a) / w - mean_a**2, 0.0)
    var_b = np.maximum(box(wb * b) / w - mean_b**2, 0.0)
    cov = box(wa * b) / w - mean_a * mean_b
    zncc = cov / np.sqrt(np.maximum(var_a * var_b, 1e-6))
    return valid & inside & seen & (zncc >= MIN_ZNCC)
