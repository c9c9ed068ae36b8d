"""Pure array functions that bring a frame or a training sample to another resolution.

The cache stage (``kittiprep cache``) uses them to bring KITTI frames to cache
resolution, the trainer to serve a cache at another size; the rules are recorded in
every cache file's attributes (:data:`RESIZE_RULES`, :data:`IMAGE_RULE`, ...).

- **Pixel centres.** Pixel ``c`` covers ``[c - 0.5, c + 0.5)``; resizing width ``W0 -> W``
  maps a continuous coordinate ``u`` to ``(u + 0.5) * W / W0 - 0.5`` (same for rows).
- **Images**: ``cv2.resize`` with ``INTER_AREA`` (an area average, right for shrinking),
  8-bit in, 8-bit out.
- **Sparse maps** are never interpolated. Two rules (:data:`TARGET_RESIZES`,
  ``kittiprep cache --target-resize``):

  - ``zbuffer`` (the default): each valid source pixel ``(r, c)`` goes to the target pixel
    ``(floor((r + 0.5) * H / H0), floor((c + 0.5) * W / W0))`` (the pixel containing its
    centre under the convention above), and where several land on one target pixel the
    **nearest** (smallest depth) is kept. A target pixel is valid exactly when at least
    one valid source pixel lands on it, so shrinking raises the density (KITTI's annotated
    map of 2011_09_26_drive_0001 frame 5: 19.5% at 375 x 1242, 33% at 256 x 512, 45% at
    128 x 256).
  - ``nearest``: nearest-neighbour sampling, the resize of the authors' released code
    (``tf.image.resize_images(..., NEAREST_NEIGHBOR)`` on the depth PNG). Target pixel
    ``(i, j)`` takes the source pixel containing its centre,
    ``(floor((i + 0.5) * H0 / H), floor((j + 0.5) * W0 / W))``, valid or empty, so the
    density stays that of the source (the same frame: 19.5% at 128 x 256 and 19.6% at
    256 x 512). TF1's legacy sampling takes ``floor(i * H0 / H)`` instead, which is half
    a target pixel off the images' area resize and the intrinsics below; we keep the
    pixel-centre convention, so only the density and the choice of points are the
    released code's, not that offset.
- **Intrinsics**: ``fx' = fx * W / W0``, ``cx' = (cx + 0.5) * W / W0 - 0.5``, same for y.
- **Targets**: inverse depth ``rho = 1 / depth`` in 1/m; ``disparity = bf * rho`` with
  ``bf = baseline * fx'`` at the new resolution (SemiDepth's Eq. 4), so ``bf`` scales
  with the width and ``rho`` keeps its values.
"""

from __future__ import annotations

import cv2
import numpy as np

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
    if rule not in TARGET_RESIZES:
        raise ValueError(f"target resize: expected one of {TARGET_RESIZES}, got {rule!r}")
    return rule


def _check_size(height: int, width: int) -> None:
    if int(height) < 1 or int(width) < 1:
        raise ValueError(f"output size: expected height, width >= 1, got {height} x {width}")


def resize_rgb(rgb: np.ndarray, height: int, width: int) -> np.ndarray:
    """Area-resize an 8-bit RGB image (the one image rule, :data:`IMAGE_RULE`).

    Args:
        rgb: (H0, W0, 3) uint8.

    Returns:
        (height, width, 3) uint8; ``rgb`` itself when it already has that size.
    """
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    _check_size(height, width)
    if rgb.shape[:2] == (height, width):
        return rgb
    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)


def resize_image(rgb: np.ndarray, height: int, width: int) -> np.ndarray:
    """Area-resize an RGB image and put its channels first.

    Args:
        rgb: (H0, W0, 3) uint8.

    Returns:
        (3, height, width) uint8, C-contiguous.
    """
    return np.ascontiguousarray(resize_rgb(rgb, height, width).transpose(2, 0, 1))


def resize_dense(values: np.ndarray, height: int, width: int) -> np.ndarray:
    """Bilinear resize of a dense map, e.g. a predicted inverse depth back to its image's size.

    Args:
        values: (H0, W0) float.

    Returns:
        (height, width) float32.
    """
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
    """Flat target index ``row' * W + col'`` of source pixels under the ``zbuffer`` rule
    (exact integer arithmetic).

    Args:
        rows, cols: (N,) integer source pixel coordinates.
        src_hw: ``(H0, W0)``; dst_hw: ``(H, W)``.
    """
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


def resize_sparse_nearest(depth: np.ndarray, height: int, width: int) -> np.ndarray:
    """Bring a sparse depth map to ``(height, width)`` keeping the nearest point per pixel
    (the ``zbuffer`` rule).

    Args:
        depth: (H0, W0) float depth in metres; 0, negative or non-finite = empty.

    Returns:
        (height, width) float32 depth, 0 where no source point landed.
    """
    depth = _check_map("depth", depth, height, width)
    flat_src = depth.ravel()
    valid = np.flatnonzero(_valid(flat_src))
    rows, cols = np.divmod(valid, depth.shape[1])
    flat = target_pixels(rows, cols, depth.shape, (height, width))
    out, _ = rasterize_nearest(flat, flat_src[valid].astype(np.float32), height * width, with_winner=False)
    return out.reshape(height, width)


def sample_sparse_nearest(values: np.ndarray, height: int, width: int) -> np.ndarray:
    """Bring a sparse map to ``(height, width)`` by nearest-neighbour sampling (the
    ``nearest`` rule).

    Each target pixel takes the source pixel that contains its centre (see the module
    docstring); the source's density is kept and most of its points are dropped when
    shrinking. The values are only copied, so depth and inverse depth resize alike.

    Args:
        values: (H0, W0) float depth (or inverse depth); 0, negative or non-finite = empty.

    Returns:
        (height, width) float32, 0 where the sampled source pixel is empty.
    """
    values = _check_map("depth", values, height, width)
    rows, cols = sampled_pixels(values.shape, (height, width))
    out = values[np.ix_(rows, cols)].astype(np.float32)
    out[~_valid(out)] = 0.0
    return out


def resize_sparse(depth: np.ndarray, height: int, width: int, rule: str) -> np.ndarray:
    """A sparse depth map at ``(height, width)`` by ``rule`` (one of :data:`TARGET_RESIZES`).

    Args:
        depth: (H0, W0) float depth in metres; 0, negative or non-finite = empty.

    Returns:
        (height, width) float32 depth, 0 = empty.
    """
    if check_target_resize(rule) == "zbuffer":
        return resize_sparse_nearest(depth, height, width)
    return sample_sparse_nearest(depth, height, width)


def resize_sparse_inverse(rho: np.ndarray, height: int, width: int, rule: str) -> np.ndarray:
    """A sparse inverse-depth map at ``(height, width)`` by ``rule``: :func:`resize_sparse`
    on ``1 / rho``, with the kept pixels' values copied exactly.

    Args:
        rho: (H0, W0) float inverse depth in 1/m; 0, negative or non-finite = empty.

    Returns:
        (height, width) float32 inverse depth, 0 = empty.
    """
    rho = _check_map("rho", rho, height, width)
    if check_target_resize(rule) == "nearest":
        return sample_sparse_nearest(rho, height, width)
    flat_src = rho.ravel()
    valid = np.flatnonzero(_valid(flat_src))
    rows, cols = np.divmod(valid, rho.shape[1])
    flat = target_pixels(rows, cols, rho.shape, (height, width))
    values = flat_src[valid].astype(np.float32)
    _, winner = rasterize_nearest(flat, np.float32(1.0) / values, height * width)
    out = np.zeros(height * width, dtype=np.float32)
    kept = winner >= 0
    out[kept] = values[winner[kept]]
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
