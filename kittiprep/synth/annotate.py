"""Annotated depth maps the way Uhrig et al. built KITTI's: the +-5 neighbouring motion-compensated
scans accumulated, keeping the points consistent with the surface the camera sees (here the true
depth, where stereo matching would succeed: :mod:`kittiprep.synth.stereo`) and dropping the pixels
where any scan saw something in front of it, which removes moving vehicles and their trails. The
tolerances make the default drive's density match the real map of drive 0001 frame 5
(bench/results/synth.md).
"""

from __future__ import annotations

import numpy as np

from kittiprep.geometry.projection import depth_map_from_projection, pixel_indices, rasterize_nearest

WINDOW = 5  # scans on each side
# Registration error of a neighbouring scan per frame of distance (odometry drifts).
ODOMETRY_SIGMA_M = 0.01
ODOMETRY_SIGMA_YAW = 2e-4


def misregister(points: np.ndarray, center: np.ndarray, frames_apart: int, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) world points with a random rigid error about ``center`` growing with ``frames_apart``."""
    if frames_apart == 0:
        return points
    yaw = rng.normal(0, ODOMETRY_SIGMA_YAW * frames_apart)
    shift = rng.normal(0, ODOMETRY_SIGMA_M * frames_apart, 3) * [1, 1, 0.5]
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return (points - center) @ R.T + center + shift


# A scan disagrees with the surface at a pixel when it saw something this much in front of
# it: well beyond range noise and odometry drift, well below a car's displacement in a frame.
FREE_SPACE_REL_TOL = 0.03
FREE_SPACE_ABS_TOL = 0.15
KEEP_REL_TOL, KEEP_ABS_TOL = 0.01, 0.03  # a point consistent with the surface seen


def annotated_depth(
    points: np.ndarray, T_cam_world: np.ndarray, K: np.ndarray, surface: np.ndarray, matchable: np.ndarray | None = None
) -> np.ndarray:
    """(H, W) float32 annotated map (0: no consistent point) of the accumulated (N, 3) world ``points``,
    seen by the camera ``T_cam_world``, ``K``; ``surface`` (H, W) true depth (0: sky); ``matchable`` (H, W) where
    stereo matching succeeds (None: everywhere). Kept: ``|z - true| <= KEEP_REL_TOL * true + KEEP_ABS_TOL``."""
    height, width = surface.shape
    cam = points @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    front = cam[:, 2] > 0.5
    cam = cam[front]
    uv = cam[:, :2] / cam[:, 2:3] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    col, row = np.rint(uv[:, 0]).astype(np.int64), np.rint(uv[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    truth = np.zeros(len(cam))
    truth[inside] = surface[row[inside], col[inside]]
    z = cam[:, 2]
    flat, _ = pixel_indices(uv[inside], width, height)
    nearest = rasterize_nearest(flat, z[inside], width * height, with_winner=False)[0].reshape(height, width)
    disagree = (nearest > 0) & (nearest < surface * (1 - FREE_SPACE_REL_TOL) - FREE_SPACE_ABS_TOL)
    ok = ~disagree if matchable is None else matchable & ~disagree
    keep = inside & (truth > 0) & (np.abs(z - truth) <= KEEP_REL_TOL * truth + KEEP_ABS_TOL)
    keep[inside] &= ok[row[inside], col[inside]]
    depth, _ = depth_map_from_projection(uv[keep], z[keep], width, height)
    return depth
