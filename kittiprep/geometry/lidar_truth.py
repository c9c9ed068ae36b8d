"""Raw-LiDAR ground truth for evaluation, the way monodepth2's ``eigen`` protocol makes it.

monodepth2 (Godard et al., ICCV 2019; ``export_gt_depth.py --split eigen``) scores the
Eigen test split against the raw scan projected into camera 2: no motion compensation,
points with a negative Velodyne x dropped, and as the depth of a pixel the point's
*forward distance in the Velodyne frame* (its x), the nearest such point per pixel.
That is a choice of the truth, not the projection's camera z that ``kittiprep project``
writes: the two differ by the Velodyne-to-camera offset (about 0.27 m on KITTI's rig)
and by the points' angle off the optical axis. :data:`LIDAR_DEPTHS` names both.

One difference from monodepth2's exported file is deliberate: a point lands on pixel
``(round(u), round(v))``, the pixel whose centre is nearest (the projection's own rule,
:func:`~kittiprep.geometry.projection.pixel_indices`), where monodepth2 subtracts one
from both (a one-based-index habit), so its maps sit one pixel up and left of the image.
Its merge of duplicate points (a ``sub2ind`` that also merges some neighbouring pixels)
is not reproduced either: here each pixel keeps exactly the nearest of its own points.
"""

from __future__ import annotations

import numpy as np

from kittiprep.calibration import Calibration
from kittiprep.geometry.projection import MIN_DEPTH, pixel_indices, project_to_camera, rasterize_nearest
from kittiprep.io.layout import COLOR_CAMS

# ``velodyne_x``: monodepth2's ``eigen`` truth; ``camera_z``: the depth ``project`` writes.
LIDAR_DEPTHS = ("velodyne_x", "camera_z")


def lidar_truth_map(points: np.ndarray, calib: Calibration, cam: int, depth: str = "velodyne_x") -> np.ndarray:
    """The raw scan's ground-truth depth map in rectified camera ``cam``.

    Args:
        points: (N, 3+) Velodyne points of one sweep, as recorded (not motion-compensated).
        calib: the rig's calibration; the map has its image size.
        cam: a colour camera (2 or 3).
        depth: ``velodyne_x`` (the point's forward distance in the Velodyne frame,
            monodepth2's choice) or ``camera_z`` (the depth along camera ``cam``'s axis).

    Returns:
        (H, W) float32 depth in metres, 0 where no point fell; at each pixel the point
        with the smallest ``depth``.
    """
    if depth not in LIDAR_DEPTHS:
        raise ValueError(f"depth: expected one of {LIDAR_DEPTHS}, got {depth!r}")
    if cam not in COLOR_CAMS:
        raise ValueError(f"cam: expected one of the colour cameras {COLOR_CAMS}, got {cam!r}")
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 3:
        raise ValueError(f"points: expected (N, >=3), got {points.shape}")
    ahead = np.nonzero(points[:, 0] >= 0)[0]  # monodepth2 drops the points behind the sensor
    uv, z, keep = project_to_camera(points[ahead], calib.P_velo_to_image(cam), MIN_DEPTH)
    value = points[ahead[keep], 0].astype(np.float64) if depth == "velodyne_x" else z
    width, height = calib.image_size
    flat, inside = pixel_indices(uv, width, height)
    ok = inside & (value > 0)
    out, _ = rasterize_nearest(flat[ok], value[ok], width * height, with_winner=False)
    return out.reshape(height, width)
