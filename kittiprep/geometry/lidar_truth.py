"""Raw-LiDAR ground truth for evaluation, the way monodepth2's ``eigen`` protocol makes it.

monodepth2 (``export_gt_depth.py --split eigen``) projects the raw scan, not deskewed, with
points of negative Velodyne x dropped, and takes as depth the Velodyne x (:data:`LIDAR_DEPTHS`:
that or the camera z ``project`` writes). Pixels (:data:`LIDAR_PIXELS`): ``centres``, the
nearest pixel centre and nearest point; or ``monodepth2``'s file exactly: every point ahead
projected, pixel ``(round(u) - 1, round(v) - 1)``, each pixel its last point in scan order,
then each ``sub2ind`` group (``row * (width - 1) + col - 1``, which merges ``(r + 1, 0)``
with ``(r, width - 1)``) its smallest value at the pixel of its first point.
"""

from __future__ import annotations

import numpy as np

from kitbase.errors import check_choice
from kittiprep.calibration import Calibration
from kittiprep.geometry.projection import MIN_DEPTH, pixel_indices, project_to_camera, rasterize_nearest
from kittiprep.geometry.transforms import as_points
from kittiprep.io.layout import COLOR_CAMS

LIDAR_DEPTHS = ("velodyne_x", "camera_z")
LIDAR_PIXELS = ("centres", "monodepth2")


def lidar_truth_map(
    points: np.ndarray, calib: Calibration, cam: int, depth: str = "velodyne_x", pixels: str = "centres"
) -> np.ndarray:
    """(H, W) float32 truth (m, 0 = none) of (N, 3+) raw points in colour camera ``cam`` (module doc)."""
    check_choice("depth", depth, LIDAR_DEPTHS)
    check_choice("pixels", pixels, LIDAR_PIXELS)
    if cam not in COLOR_CAMS:
        raise ValueError(f"cam: expected one of the colour cameras {COLOR_CAMS}, got {cam!r}")
    points = as_points(points)
    ahead = np.nonzero(points[:, 0] >= 0)[0]  # monodepth2 drops the points behind the sensor
    width, height = calib.image_size
    min_depth = -np.inf if pixels == "monodepth2" else MIN_DEPTH  # monodepth2 keeps every point ahead
    with np.errstate(divide="ignore", invalid="ignore"):  # a point in the camera's plane: at infinity, dropped
        uv, z, keep = project_to_camera(points[ahead], calib.P_velo_to_image(cam), min_depth)
    value = points[ahead[keep], 0].astype(np.float64) if depth == "velodyne_x" else z
    if pixels == "monodepth2":
        return _monodepth2_raster(uv, value, width, height)
    flat, inside = pixel_indices(uv, width, height)
    ok = inside & (value > 0)
    out, _ = rasterize_nearest(flat[ok], value[ok], width * height, with_winner=False)
    return out.reshape(height, width)


def _monodepth2_raster(uv: np.ndarray, value: np.ndarray, width: int, height: int) -> np.ndarray:
    """monodepth2's raster (module doc) of (N, 2) ``uv`` in scan order (inf, NaN dropped)."""
    col, row = np.round(uv[:, 0]) - 1, np.round(uv[:, 1]) - 1
    inside = (col >= 0) & (row >= 0) & (col < width) & (row < height)
    col, row, value = col[inside].astype(np.int64), row[inside].astype(np.int64), value[inside]
    out = np.zeros(height * width, dtype=np.float64)
    if value.size:
        flat = row * width + col
        pixel, first_from_end = np.unique(flat[::-1], return_index=True)
        out[pixel] = value[flat.size - 1 - first_from_end]  # each pixel: its last point's value
        index = row * (width - 1) + col - 1  # monodepth2's sub2ind
        groups, first, members = np.unique(index, return_index=True, return_inverse=True)
        smallest = np.full(groups.size, np.inf)
        np.minimum.at(smallest, members, value)
        shared = np.bincount(members) > 1
        out[flat[first[shared]]] = smallest[shared]
    out[out < 0] = 0
    return out.reshape(height, width).astype(np.float32)
