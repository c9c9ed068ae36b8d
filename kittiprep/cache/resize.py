"""Pure array functions that bring a frame to cache resolution.

Conventions (recorded in every cache file's attributes):

- **Pixel centres.** Pixel ``c`` covers ``[c - 0.5, c + 0.5)``; resizing width ``W0 -> W``
  maps a continuous coordinate ``u`` to ``(u + 0.5) * W / W0 - 0.5`` (same for rows).
- **Images**: ``cv2.resize`` with ``INTER_AREA`` (an area average, right for shrinking),
  stored as (3, H, W) uint8 RGB.
- **Sparse maps** are never interpolated: each valid source pixel ``(r, c)`` goes to the
  target pixel ``(floor((r + 0.5) * H / H0), floor((c + 0.5) * W / W0))`` (the pixel
  containing its centre under the convention above), and where several land on one
  target pixel the **nearest** (smallest depth) is kept, a z-buffer. A target pixel is
  valid exactly when at least one valid source pixel lands on it.
- **Intrinsics**: ``fx' = fx * W / W0``, ``cx' = (cx + 0.5) * W / W0 - 0.5``, same for y.
- **Targets**: inverse depth ``rho = 1 / depth`` in 1/m; ``disparity = bf * rho`` with
  ``bf = baseline * fx'`` at cache resolution (SemiDepth's Eq. 4).
"""

from __future__ import annotations

import cv2
import numpy as np

from kittiprep.geometry.projection import rasterize_nearest

RESIZE_RULE = ("sparse maps: valid source pixel (r, c) -> target (floor((r+0.5)*H/H0), floor((c+0.5)*W/W0)); "
               "nearest depth kept per target pixel (z-buffer); no interpolation")
IMAGE_RULE = "cv2.resize INTER_AREA, RGB, stored (3, H, W) uint8"
INTRINSICS_RULE = "fx' = fx*W/W0, cx' = (cx+0.5)*W/W0-0.5, fy' = fy*H/H0, cy' = (cy+0.5)*H/H0-0.5 (pixel centres)"
TARGET_RULE = "rho = 1/depth (1/m), float32; disparity (pixels at cache resolution) = bf * rho, bf = baseline * fx'"


def resize_image(rgb: np.ndarray, height: int, width: int) -> np.ndarray:
    """Area-resize an RGB image and put its channels first.

    Args:
        rgb: (H0, W0, 3) uint8.

    Returns:
        (3, height, width) uint8, C-contiguous.
    """
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    small = rgb if rgb.shape[:2] == (height, width) else cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(small.transpose(2, 0, 1))


def target_pixels(rows: np.ndarray, cols: np.ndarray, src_hw: tuple[int, int], dst_hw: tuple[int, int]) -> np.ndarray:
    """Flat target index ``row' * W + col'`` of source pixels (exact integer arithmetic).

    Args:
        rows, cols: (N,) integer source pixel coordinates.
        src_hw: ``(H0, W0)``; dst_hw: ``(H, W)``.
    """
    (h0, w0), (h, w) = src_hw, dst_hw
    r = ((2 * rows.astype(np.int64) + 1) * h) // (2 * h0)
    c = ((2 * cols.astype(np.int64) + 1) * w) // (2 * w0)
    return r * w + c


def resize_sparse_nearest(depth: np.ndarray, height: int, width: int) -> np.ndarray:
    """Bring a sparse depth map to ``(height, width)`` keeping the nearest point per pixel.

    Args:
        depth: (H0, W0) float depth in metres; 0, negative or non-finite = empty.

    Returns:
        (height, width) float32 depth, 0 where no source point landed.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth: expected (H, W), got shape {depth.shape}")
    flat_src = depth.ravel()
    valid = np.flatnonzero(np.isfinite(flat_src) & (flat_src > 0))
    rows, cols = np.divmod(valid, depth.shape[1])
    flat = target_pixels(rows, cols, depth.shape, (height, width))
    out, _ = rasterize_nearest(flat, flat_src[valid].astype(np.float32), height * width, with_winner=False)
    return out.reshape(height, width)


def sparse_inverse_depth(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The valid pixels of a sparse depth map as ``(index, rho)``.

    Args:
        depth: (H, W) float32 depth, 0 = empty.

    Returns:
        ``index``: (M,) uint32 flat pixel indices ``row * W + col``, ascending;
        ``rho``: (M,) float32 inverse depth ``1 / depth`` in 1/m.
    """
    flat = np.asarray(depth, dtype=np.float32).ravel()
    index = np.flatnonzero(flat > 0)
    if flat.size > np.iinfo(np.uint32).max:
        raise ValueError("depth map too large for uint32 pixel indices")
    return index.astype(np.uint32), np.float32(1.0) / flat[index]


def dense_inverse_depth(index: np.ndarray, rho: np.ndarray, height: int, width: int) -> np.ndarray:
    """Inverse of :func:`sparse_inverse_depth` for rho: (height, width) float32, 0 where no target."""
    out = np.zeros(height * width, dtype=np.float32)
    out[index] = rho
    return out.reshape(height, width)


def scale_intrinsics(K: np.ndarray, src_size: tuple[int, int], dst_size: tuple[int, int]) -> np.ndarray:
    """Intrinsics of a resized image (pixel-centre convention, see the module docstring).

    Args:
        K: (3, 3) intrinsics at ``src_size``.
        src_size, dst_size: ``(width, height)``.

    Returns:
        (3, 3) float64.
    """
    (w0, h0), (w, h) = src_size, dst_size
    sx, sy = w / w0, h / h0
    out = np.array(K, dtype=np.float64, copy=True)
    if out.shape != (3, 3):
        raise ValueError(f"K: expected (3, 3), got {out.shape}")
    out[0, 0] *= sx
    out[0, 1] *= sx
    out[0, 2] = (out[0, 2] + 0.5) * sx - 0.5
    out[1, 1] *= sy
    out[1, 2] = (out[1, 2] + 0.5) * sy - 0.5
    return out
