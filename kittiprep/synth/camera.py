"""Synthetic rectified cameras: ray-cast images and dense true depth with open3d."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from kittiprep.calibration import Calibration, invert_rigid
from kittiprep.synth.scene import SceneMesh
from kittiprep.synth.textures import shade, sky_color

INVALID = o3d.t.geometry.RaycastingScene.INVALID_ID


@dataclass(frozen=True)
class RectifiedCamera:
    """One rectified KITTI camera.

    Attributes:
        cam: camera index 0-3.
        K: (3, 3) intrinsics.
        t_rect: (3,) translation from the rectified camera-0 frame (x_cam = x_rect0 + t).
        width, height: image size in pixels.
    """

    cam: int
    K: np.ndarray
    t_rect: np.ndarray
    width: int
    height: int

    @classmethod
    def from_calibration(cls, calib: Calibration, cam: int) -> "RectifiedCamera":
        w, h = calib.image_size
        return cls(cam, calib.K(cam), calib.t_rect(cam), w, h)

    def pixel_directions(self) -> np.ndarray:
        """(H*W, 3) float32 camera-frame rays through pixel centres (u = column, v = row), z = 1."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        uv1 = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], 1)
        return (uv1 @ np.linalg.inv(self.K).T).astype(np.float32)

    def T_world_cam(self, T_world_rect0: np.ndarray) -> np.ndarray:
        """(4, 4) world pose of this camera given the rectified camera-0 pose."""
        T = np.eye(4)
        T[:3, 3] = -self.t_rect
        return T_world_rect0 @ T


def cast(scene: o3d.t.geometry.RaycastingScene, origins: np.ndarray, directions: np.ndarray) -> dict[str, np.ndarray]:
    """Cast rays; ``t_hit`` is in units of the (unnormalised) direction length."""
    rays = np.empty((len(directions), 6), dtype=np.float32)
    rays[:, :3] = origins
    rays[:, 3:] = directions
    ans = scene.cast_rays(o3d.core.Tensor(rays))
    return {"t_hit": ans["t_hit"].numpy(), "prim": ans["primitive_ids"].numpy(), "normal": ans["primitive_normals"].numpy()}


def render(
    scene: o3d.t.geometry.RaycastingScene,
    mesh: SceneMesh,
    camera: RectifiedCamera,
    T_world_cam: np.ndarray,
    directions: np.ndarray,
    tile: np.ndarray,
    sun: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Render one camera.

    Args:
        directions: (H*W, 3) from :meth:`RectifiedCamera.pixel_directions` (reused per frame).

    Returns:
        ``(linear_rgb, depth)``: (H, W, 3) float32 in [0, 1] and (H, W) float32 true
        depth (camera z, metres; 0 where the ray sees the sky).
    """
    R, origin = T_world_cam[:3, :3], T_world_cam[:3, 3]
    dirs_world = directions @ R.T.astype(np.float32)
    hit = cast(scene, origin, dirs_world)
    t = hit["t_hit"]
    ok = np.isfinite(t) & (hit["prim"] != INVALID)
    color = np.empty((t.size, 3), dtype=np.float32)
    color[~ok] = sky_color(dirs_world[~ok], tile)
    idx = np.nonzero(ok)[0]
    prim = hit["prim"][idx].astype(np.int64)
    n = hit["normal"][idx]
    d = dirs_world[idx]
    dot = np.einsum("ij,ij->i", n, d)
    n[dot > 0] *= -1.0  # face the viewer
    ray_len = np.sqrt(np.einsum("ij,ij->i", d, d))
    cos_inc = np.abs(dot) / ray_len
    depth_hit = t[idx]  # z = 1 directions: t_hit is camera depth
    footprint = depth_hit * ray_len / camera.K[0, 0] / np.maximum(cos_inc, 0.15)
    points = origin + d * depth_hit[:, None]
    color[idx] = shade(points, n, depth_hit * ray_len, footprint, mesh.material[prim], mesh.color[prim], tile, sun)
    depth = np.where(ok, t, 0.0).astype(np.float32)
    return color.reshape(camera.height, camera.width, 3), depth.reshape(camera.height, camera.width)


def visible_from(scene: o3d.t.geometry.RaycastingScene, origin: np.ndarray, points: np.ndarray, tol: float = 0.05, rel_tol: float = 0.01) -> np.ndarray:
    """Whether each world point is seen from ``origin``: no surface blocks the line of
    sight more than ``tol + rel_tol * distance`` in front of it.

    The margin keeps "occluded" meaningful: a road point hidden by the 4 mm step of a
    lane marking, or a wall point behind the wall's own corner, has the depth of the
    surface the camera sees at that pixel and is not an occlusion artifact.

    Args:
        origin: (3,) viewpoint; points: (N, 3) world points on the scene's surfaces.

    Returns:
        (N,) bool.
    """
    d = points - origin
    dist = np.linalg.norm(d, axis=1)
    hit = cast(scene, origin, d)
    return hit["t_hit"] * dist >= dist * (1 - rel_tol) - tol


def rect0_pose(T_world_velo: np.ndarray, calib: Calibration) -> np.ndarray:
    """(4, 4) world pose of the rectified camera-0 frame given the Velodyne pose."""
    return T_world_velo @ invert_rigid(calib.T_rect0_velo)
