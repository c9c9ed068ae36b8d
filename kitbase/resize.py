"""Array functions that bring a frame or a training sample to another resolution.

Pixel ``c`` covers ``[c - 0.5, c + 0.5)``: resizing ``W0 -> W`` maps ``u`` to
``(u + 0.5) * W / W0 - 0.5`` (rows alike). Images are area-averaged (``INTER_AREA``);
sparse maps are never interpolated (:data:`TARGET_RESIZES`):

- ``zbuffer`` (default): valid source pixel ``(r, c)`` goes to target pixel
  ``(floor((r + 0.5) * H / H0), floor((c + 0.5) * W / W0))``, the nearest depth kept, so
  shrinking raises the density;
- ``nearest``: target ``(i, j)`` samples source ``(floor((i + 0.5) * H0 / H), ...)``, valid
  or empty, keeping the source's density, as the released code's nearest-neighbour resize
  (without TF1's half-pixel offset, so that it agrees with the images and intrinsics).

Intrinsics: ``fx' = fx * W / W0``, ``cx' = (cx + 0.5) * W / W0 - 0.5``. Targets: inverse
depth ``rho`` (1/m) keeps its values; ``disparity = bf * rho`` with ``bf`` scaling with W.
The rules are recorded in every cache file (:data:`RESIZE_RULES`, :data:`IMAGE_RULE`, ...).
"""

from __future__ import annotations

import cv2
import numpy as np

from kitbase.errors import check_choice
from kitbase.zbuffer import rasterize_nearest

TARGET_RESIZES = ("zbuffer", "nearest")
DEFAULT_TARGET_RESIZE = "zbuffer"  # a cache's rule unless asked, and a dataset's that records none
PAPER_SIZE = (256, 512)  # (height, width): the paper's network input, the cache's and the trainer's default size
RESIZE_RULES = {
    "zbuffer": (
        "sparse maps: valid source pixel (r, c) -> target (floor((r+0.5)*H/H0), floor((c+0.5)*W/W0)); "
        "nearest depth kept per target pixel (z-buffer); no interpolation"
    ),
    "nearest": (
        "sparse maps: target pixel (i, j) <- source pixel (floor((i+0.5)*H0/H), floor((j+0.5)*W0/W)), "
        "valid or empty (nearest-neighbour sampling, as the released SemiDepth code); no interpolation"
    ),
}
IMAGE_RULE = "cv2.resize INTER_AREA, RGB, stored (3, H, W) uint8"
INTRINSICS_RULE = "fx' = fx*W/W0, cx' = (cx+0.5)*W/W0-0.5, fy' = fy*H/H0, cy' = (cy+0.5)*H/H0-0.5 (pixel centres)"
TARGET_RULE = "rho = 1/depth (1/m), float32; disparity (pixels at cache resolution) = bf * rho, bf = baseline * fx'"


def check_target_resize(rule: str) -> str:
    """``rule`` if it is one of :data:`TARGET_RESIZES`, else ValueError naming the choices."""
    check_choice("target resize", rule, TARGET_RESIZES)
    return rule


def _check_size(height: int, width: int) -> None:
    if int(height) < 1 or int(width) < 1:
        raise ValueError(f"output size: expected height, width >= 1, got {height} x {width}")


def resize_rgb(rgb: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H0, W0, 3) uint8 -> (height, width, 3) uint8 by :data:`IMAGE_RULE` (``rgb`` itself at that size)."""
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    _check_size(height, width)
    if rgb.shape[:2] == (height, width):
        return rgb
    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)


def resize_image(rgb: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H0, W0, 3) uint8 -> (3, height, width) uint8, C-contiguous (:func:`resize_rgb`)."""
    return np.ascontiguousarray(resize_rgb(rgb, height, width).transpose(2, 0, 1))


def resize_dense(values: np.ndarray, height: int, width: int) -> np.ndarray:
    """Bilinear resize of a dense (H0, W0) map to (height, width) float32."""
    _check_size(height, width)
    if values.ndim != 2:
        raise ValueError(f"values: expected an (H, W) map, got {values.shape}")
    return cv2.resize(np.asarray(values, dtype=np.float32), (width, height), interpolation=cv2.INTER_LINEAR)


def resize_image_chw(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """:func:`resize_rgb` for a channels-first image: (3, H0, W0) uint8 -> (3, height, width) uint8."""
    if image.ndim != 3 or image.shape[0] != 3:
        raise ValueError(f"image: expected (3, H, W) uint8, got {image.shape} {image.dtype}")
    return resize_image(np.ascontiguousarray(image.transpose(1, 2, 0)), height, width)


def target_pixels(rows: np.ndarray, cols: np.ndarray, src_hw: tuple[int, int], dst_hw: tuple[int, int]) -> np.ndarray:
    """Flat target index ``row' * W + col'`` of (N,) source pixels under the ``zbuffer`` rule (exact integers)."""
    (h0, w0), (h, w) = src_hw, dst_hw
    r = ((2 * rows.astype(np.int64) + 1) * h) // (2 * h0)
    c = ((2 * cols.astype(np.int64) + 1) * w) // (2 * w0)
    return r * w + c


def sampled_pixels(src_hw: tuple[int, int], dst_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Source rows (H,) and columns (W,) the target pixels sample under the ``nearest`` rule."""
    (h0, w0), (h, w) = src_hw, dst_hw
    rows = ((2 * np.arange(h, dtype=np.int64) + 1) * h0) // (2 * h)
    cols = ((2 * np.arange(w, dtype=np.int64) + 1) * w0) // (2 * w)
    return rows, cols


def _valid(values: np.ndarray) -> np.ndarray:
    return np.isfinite(values) & (values > 0)


def _check_map(name: str, values: np.ndarray, height: int, width: int) -> np.ndarray:
    values = np.asarray(values)
    if values.ndim != 2:
        raise ValueError(f"{name}: expected (H, W), got shape {values.shape}")
    _check_size(height, width)
    return values


def _landing(values: np.ndarray, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``zbuffer`` target index and float32 value of each valid source pixel."""
    flat_src = values.ravel()
    valid = np.flatnonzero(_valid(flat_src))
    rows, cols = np.divmod(valid, values.shape[1])
    return target_pixels(rows, cols, values.shape, (height, width)), flat_src[valid].astype(np.float32)


def resize_sparse_nearest(depth: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H0, W0) depth (m; <= 0 or non-finite = empty) -> (height, width) float32 by ``zbuffer``, 0 = empty."""
    flat, values = _landing(_check_map("depth", depth, height, width), height, width)
    out, _ = rasterize_nearest(flat, values, height * width, with_winner=False)
    return out.reshape(height, width)


def sample_sparse_nearest(values: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H0, W0) depth or inverse depth -> (height, width) float32 by ``nearest`` (values copied), 0 = empty."""
    values = _check_map("depth", values, height, width)
    rows, cols = sampled_pixels(values.shape, (height, width))
    out = values[np.ix_(rows, cols)].astype(np.float32)
    out[~_valid(out)] = 0.0
    return out


def resize_sparse(depth: np.ndarray, height: int, width: int, rule: str) -> np.ndarray:
    """(H0, W0) depth (m) -> (height, width) float32 by ``rule`` (:data:`TARGET_RESIZES`), 0 = empty."""
    if check_target_resize(rule) == "zbuffer":
        return resize_sparse_nearest(depth, height, width)
    return sample_sparse_nearest(depth, height, width)


def resize_sparse_inverse(rho: np.ndarray, height: int, width: int, rule: str) -> np.ndarray:
    """:func:`resize_sparse` of (H0, W0) inverse depth (1/m) on ``1 / rho``, kept values copied exactly."""
    rho = _check_map("rho", rho, height, width)
    if check_target_resize(rule) == "nearest":
        return sample_sparse_nearest(rho, height, width)
    flat, values = _landing(rho, height, width)
    _, winner = rasterize_nearest(flat, np.float32(1.0) / values, height * width)
    out = np.zeros(height * width, dtype=np.float32)
    kept = winner >= 0
    out[kept] = values[winner[kept]]
    return out.reshape(height, width)


def sparse_inverse_depth(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) depth (0 = empty) -> ``(index, rho)``: (M,) uint32 ascending flat indices, (M,) float32 1/depth."""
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
    """(3, 3) float64 intrinsics of ``K`` resized from ``src_size`` to ``dst_size`` (both ``(width, height)``)."""
    (w0, h0), (w, h) = src_size, dst_size
    sx, sy = w / w0, h / h0
    out = np.array(K, dtype=np.float64, copy=True)
    if out.shape != (3, 3):
        raise ValueError(f"K: expected (3, 3), got {out.shape}")
    out[0, :2] *= sx  # fx and the skew
    out[1, 1] *= sy
    out[:2, 2] = (out[:2, 2] + 0.5) * (sx, sy) - 0.5
    return out
