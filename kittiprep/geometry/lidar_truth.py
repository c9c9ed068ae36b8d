"""Raw-LiDAR ground truth for evaluation, the way monodepth2's ``eigen`` protocol makes it.

monodepth2 (Godard et al., ICCV 2019; ``export_gt_depth.py --split eigen``) scores the
Eigen test split against the raw scan projected into camera 2: no motion compensation,
points with a negative Velodyne x dropped, and as the depth of a pixel the point's
*forward distance in the Velodyne frame* (its x), the nearest such point per pixel.
That is a choice of the truth, not the projection's camera z that ``kittiprep project``
writes: the two differ by the Velodyne-to-camera offset (about 0.27 m on KITTI's rig)
and by the points' angle off the optical axis. :data:`LIDAR_DEPTHS` names both.

Where a point lands is a choice too (:data:`LIDAR_PIXELS`):

- ``centres`` (the default): pixel ``(round(u), round(v))``, the pixel whose centre is
  nearest (the projection's own rule,
  :func:`~kittiprep.geometry.projection.pixel_indices`), points in front of the camera
  only, and each pixel keeps the nearest of its own points;
- ``monodepth2``: its exported file exactly (``export_gt_depth.py``, ``generate_depth_map``):
  every point ahead of the sensor projected (no test of the camera z), pixel
  ``(round(u) - 1, round(v) - 1)`` (a one-based-index habit: its maps sit one pixel up and
  left of the image), each pixel the value of its last point in scan order, then, for
  each group of points that its ``sub2ind`` (``row * (width - 1) + col - 1``) gives one
  index, the group's smallest value written to the pixel of the group's first point. That
  index merges pixel ``(r + 1, 0)`` with ``(r, width - 1)``, so at the image's left and
  right edges a pixel can take its neighbour's depth; elsewhere it is the nearest point.

``semidepth evaluate --protocol eigen`` scores against ``monodepth2``'s map, so that its
numbers are monodepth2's; ``--ground-truth lidar`` alone uses ``centres``.
"""

from __future__ import annotations

import numpy as np

from kittiprep.calibration import Calibration
from kittiprep.geometry.projection import MIN_DEPTH, pixel_indices, project_to_camera, rasterize_nearest
from kittiprep.io.layout import COLOR_CAMS

# ``velodyne_x``: monodepth2's ``eigen`` truth; ``camera_z``: the depth ``project`` writes.
LIDAR_DEPTHS = ("velodyne_x", "camera_z")
# ``centres``: the nearest pixel centre, nearest point; ``monodepth2``: its exported file's rule.
LIDAR_PIXELS = ("centres", "monodepth2")


def lidar_truth_map(
    points: np.ndarray, calib: Calibration, cam: int, depth: str = "velodyne_x", pixels: str = "centres"
) -> np.ndarray:
    """The raw scan's ground-truth depth map in rectified camera ``cam``.

    Args:
        points: (N, 3+) Velodyne points of one sweep, as recorded (not motion-compensated).
        calib: the rig's calibration; the map has its image size.
        cam: a colour camera (2 or 3).
        depth: ``velodyne_x`` (the point's forward distance in the Velodyne frame,
            monodepth2's choice) or ``camera_z`` (the depth along camera ``cam``'s axis).
        pixels: ``centres`` or ``monodepth2`` (:data:`LIDAR_PIXELS`, the module's text).

    Returns:
        (H, W) float32 depth in metres, 0 where no point fell; with ``centres`` at each pixel
        the point with the smallest ``depth``.
    """
    if depth not in LIDAR_DEPTHS:
        raise ValueError(f"depth: expected one of {LIDAR_DEPTHS}, got {depth!r}")
    if pixels not in LIDAR_PIXELS:
        raise ValueError(f"pixels: expected one of {LIDAR_PIXELS}, got {pixels!r}")
    if cam not in COLOR_CAMS:
        raise ValueError(f"cam: expected one of the colour cameras {COLOR_CAMS}, got {cam!r}")
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 3:
        raise ValueError(f"points: expected (N, >=3), got {points.shape}")
    ahead = np.nonzero(points[:, 0] >= 0)[0]  # monodepth2 drops the points behind the sensor
    width, height = calib.image_size
    if pixels == "monodepth2":
        with np.errstate(
            divide="ignore", invalid="ignore"
        ):  # a point in the camera's plane projects to infinity: dropped
            uv, z, keep = project_to_camera(points[ahead], calib.P_velo_to_image(cam), -np.inf)
        value = points[ahead[keep], 0].astype(np.float64) if depth == "velodyne_x" else z
        return _monodepth2_raster(uv, value, width, height)
    uv, z, keep = project_to_camera(points[ahead], calib.P_velo_to_image(cam), MIN_DEPTH)
    value = points[ahead[keep], 0].astype(np.float64) if depth == "velodyne_x" else z
    flat, inside = pixel_indices(uv, width, height)
    ok = inside & (value > 0)
    out, _ = rasterize_nearest(flat[ok], value[ok], width * height, with_winner=False)
    return out.reshape(height, width)


def _monodepth2_raster(uv: np.ndarray, value: np.ndarray, width: int, height: int) -> np.ndarray:
    """monodepth2's raster of projected points (the module's text): (H, W) float32, 0 = none.

    Args:
        uv: (N, 2) pixel coordinates (may be infinite or NaN: dropped), in scan order.
        value: (N,) each point's depth.
    """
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
