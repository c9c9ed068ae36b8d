"""Projection of Velodyne points into a rectified camera with a true z-buffer."""

from __future__ import annotations

import numpy as np


def project_to_camera(points: np.ndarray, P_velo_to_image: np.ndarray, min_depth: float = 0.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project Velodyne points with a (3, 4) matrix ``P_rect_0X @ R_rect_00 @ T_cam0_velo``.

    Args:
        points: (N, 3+) Velodyne coordinates.
        P_velo_to_image: (3, 4) projection.
        min_depth: points nearer than this (or behind the camera) are dropped.

    Returns:
        ``(u, v, z, index)``-like tuple ``(uv, z, keep)``: (M, 2) float64 pixel
        coordinates, (M,) depth (camera z) and (M,) indices into ``points``.
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 3:
        raise ValueError(f"points: expected (N, >=3), got {points.shape}")
    if np.shape(P_velo_to_image) != (3, 4):
        raise ValueError(f"P_velo_to_image: expected (3, 4), got {np.shape(P_velo_to_image)}")
    xyz = points[:, :3].astype(np.float64)
    h = xyz @ P_velo_to_image[:, :3].T + P_velo_to_image[:, 3]
    keep = np.nonzero(h[:, 2] > min_depth)[0]
    h = h[keep]
    uv = h[:, :2] / h[:, 2:3]
    return uv, h[:, 2], keep


def depth_map_from_projection(uv: np.ndarray, z: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Rasterise projected points into a sparse depth map, nearest point per pixel.

    Pixel of a point = ``(round(u), round(v))``; points outside the image are dropped.

    Returns:
        ``(depth, winner)``: (H, W) float32 depth (0 = empty) and (H, W) int64 index
        into ``uv``/``z`` of the point kept at each pixel (-1 = empty).
    """
    col = np.rint(uv[:, 0]).astype(np.int64)
    row = np.rint(uv[:, 1]).astype(np.int64)
    inside = np.nonzero((col >= 0) & (col < width) & (row >= 0) & (row < height))[0]
    flat = row[inside] * width + col[inside]
    # Sort by pixel, then by depth: the first entry of each pixel group is the nearest.
    order = np.lexsort((z[inside], flat))
    flat_sorted = flat[order]
    first = np.ones(flat_sorted.size, dtype=bool)
    first[1:] = flat_sorted[1:] != flat_sorted[:-1]
    chosen = inside[order[first]]
    depth = np.zeros(height * width, dtype=np.float32)
    winner = np.full(height * width, -1, dtype=np.int64)
    depth[flat_sorted[first]] = z[chosen]
    winner[flat_sorted[first]] = chosen
    return depth.reshape(height, width), winner.reshape(height, width)
