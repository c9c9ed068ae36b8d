"""Projection of Velodyne points into the rectified cameras with a true z-buffer.

Pixel ``(round(u), round(v))``, depth the camera z; the nearest point wins a pixel
(monodepth2's ``sub2ind`` merge of neighbouring pixels is not reproduced).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from kitbase.zbuffer import rasterize_nearest  # noqa: F401  (kittiprep.synth imports it from here)
from kittiprep.calibration import Calibration
from kittiprep.geometry.transforms import as_points
from kittiprep.io.layout import COLOR_CAMS

# Points nearer than this to the camera (or behind it) are dropped.
MIN_DEPTH = 0.1


def project_to_camera(
    points: np.ndarray, P_velo_to_image: np.ndarray, min_depth: float = MIN_DEPTH
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(uv, z, keep)`` of (N, 3+) Velodyne points through a (3, 4) ``P_rect_0X @ R_rect_00 @ T_cam0_velo``:
    (M, 2) float64 pixels, (M,) camera depth and indices of the points deeper than ``min_depth``."""
    points = as_points(points)
    if np.shape(P_velo_to_image) != (3, 4):
        raise ValueError(f"P_velo_to_image: expected (3, 4), got {np.shape(P_velo_to_image)}")
    xyz = points[:, :3].astype(np.float64)
    h = xyz @ P_velo_to_image[:, :3].T + P_velo_to_image[:, 3]
    keep = np.nonzero(h[:, 2] > min_depth)[0]
    h = h[keep]
    return h[:, :2] / h[:, 2:3], h[:, 2], keep


def pixel_indices(uv: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat pixel index ``row * width + col`` of each (u, v), and the mask of those inside."""
    col = np.rint(uv[:, 0]).astype(np.int64)
    row = np.rint(uv[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    return row * width + col, inside


def depth_map_from_projection(uv: np.ndarray, z: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """``(depth, winner)``: (H, W) float32 nearest depth (0 = empty), (H, W) int64 index of its point (-1)."""
    flat, inside = pixel_indices(uv, width, height)
    idx = np.nonzero(inside)[0]
    depth, winner = rasterize_nearest(flat[idx], z[idx], width * height)
    winner = np.where(winner >= 0, idx[np.maximum(winner, 0)], -1)
    return depth.reshape(height, width), winner.reshape(height, width)


def project_scan(
    points: np.ndarray, calib: Calibration, cams: Iterable[int] = COLOR_CAMS, min_depth: float = MIN_DEPTH
) -> dict[int, np.ndarray]:
    """``{cam: (H, W) float32 depth}`` (0 = empty) of (N, 3+) Velodyne points: the result of
    :func:`project_to_camera` and :func:`depth_map_from_projection`, faster (rectified cameras
    differ by a translation only, so the scan is transformed once and pre-filtered)."""
    points = as_points(points)
    width, height = calib.image_size
    cams = tuple(cams)
    M = {c: calib.P_velo_to_image(c) for c in cams}
    ref = M[cams[0]]
    if any(not np.array_equal(M[c][:, :3], ref[:, :3]) for c in cams):
        raise ValueError("project_scan: the cameras must differ by a translation only (rectified rig)")
    # Cheap float32 pre-filter on the union of the views, with a safety margin: in
    # camera 0's terms the others only shift the bounds by their offsets.
    xyz32 = points[:, :3].astype(np.float32, copy=False)
    uvw0 = xyz32 @ ref[:, :3].T.astype(np.float32)
    du, dv = ([M[c][k, 3] - ref[k, 3] for c in cams] for k in (0, 1))
    uw, vw, w = (uvw0[:, k] + np.float32(ref[k, 3]) for k in range(3))
    keep = (w > min_depth - 0.01) & (uw > -2.0 * w - max(du)) & (uw < (width + 1.0) * w - min(du))
    keep &= (vw > -2.0 * w - max(dv)) & (vw < (height + 1.0) * w - min(dv))
    # np.compress, not boolean row indexing of the (N, 4) array: faster (bench/results/projection.md).
    sub = np.compress(keep, points, axis=0)[:, :3].astype(np.float64)
    shared = sub @ ref[:, :3].T  # the cameras share the 3x3 part of M
    out = {}
    with np.errstate(divide="ignore", invalid="ignore"):
        for c in cams:
            z = shared[:, 2] + M[c][2, 3]
            col, row = (np.rint((shared[:, k] + M[c][k, 3]) / z) for k in (0, 1))
            ok = (z > min_depth) & (col >= 0) & (col < width) & (row >= 0) & (row < height)
            flat = np.compress(ok, row).astype(np.int64) * width + np.compress(ok, col).astype(np.int64)
            depth, _ = rasterize_nearest(flat, np.compress(ok, z), width * height, with_winner=False)
            out[c] = depth.reshape(height, width)
    return out
