"""Synthetic rectified cameras: ray-cast images and dense true depth with open3d."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kittiprep.calibration import Calibration, invert_rigid, rigid
from kittiprep.synth.raycast import SceneCaster
from kittiprep.synth.textures import Surface, shade, sky_color

if TYPE_CHECKING:
    from kittiprep.synth.world import World


@dataclass(frozen=True)
class RectifiedCamera:
    """One rectified KITTI camera: ``K`` (3, 3), ``t_rect`` (3,) from rectified camera 0 (x_cam = x_rect0 + t)."""

    K: np.ndarray
    t_rect: np.ndarray
    width: int
    height: int

    @classmethod
    def from_calibration(cls, calib: Calibration, cam: int) -> RectifiedCamera:
        return cls(calib.K(cam), calib.t_rect(cam), *calib.image_size)

    def pixel_directions(self) -> np.ndarray:
        """(H*W, 3) float32 camera-frame rays through pixel centres (u = column, v = row), z = 1."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        uv1 = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], 1)
        return (uv1 @ np.linalg.inv(self.K).T).astype(np.float32)

    def T_world_cam(self, T_world_rect0: np.ndarray) -> np.ndarray:
        """(4, 4) world pose of this camera given the rectified camera-0 pose."""
        return T_world_rect0 @ rigid(np.eye(3), -self.t_rect)


def render(
    world: World, camera: RectifiedCamera, T_world_cam: np.ndarray, time: float, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One camera of ``world`` at one instant (the moving vehicles where they are at ``time``); ``directions``:
    :meth:`RectifiedCamera.pixel_directions`. Returns (H, W, 3) float32 linear RGB in [0, 1], (H, W)
    float32 true depth (camera z, m; 0: sky) and (H, W) int16 moving vehicle seen (-1: none)."""
    R, origin = T_world_cam[:3, :3], T_world_cam[:3, 3]
    dirs_world = directions @ R.T.astype(np.float32)
    hit, tile = world.caster.cast(origin, dirs_world, time), world.tile
    ok = hit.ok
    color = np.empty((ok.size, 3), dtype=np.float32)
    color[~ok] = sky_color(dirs_world[~ok], tile)
    idx = np.nonzero(ok)[0]
    n, d = np.array(hit.normal[idx]), dirs_world[idx]
    dot = np.einsum("ij,ij->i", n, d)
    n[dot > 0] *= -1.0  # face the viewer
    ray_len = np.sqrt(np.einsum("ij,ij->i", d, d))
    cos_inc = np.abs(dot) / ray_len
    depth_hit = hit.t[idx]  # z = 1 directions: t_hit is camera depth
    footprint = depth_hit * ray_len / camera.K[0, 0] / np.maximum(cos_inc, 0.15)
    view, distance = d / ray_len[:, None], depth_hit * ray_len
    surface = Surface(hit.texture_point[idx], n, view, distance, footprint, hit.material[idx], hit.color[idx])
    color[idx] = shade(surface, tile, world.sun)
    depth = np.where(ok, hit.t, 0.0).astype(np.float32)
    shape = (camera.height, camera.width)
    return color.reshape(*shape, 3), depth.reshape(shape), hit.vehicle.reshape(shape)


def visible_from(
    caster: SceneCaster, origin: np.ndarray, points: np.ndarray, time: float, tol: float = 0.05, rel_tol: float = 0.01
) -> np.ndarray:
    """(N,) bool: whether each (N, 3) world point is seen from ``origin`` at ``time``: no surface (the
    moving vehicles where they are then) blocks the line of sight more than ``tol + rel_tol * distance``
    in front of it. The margin keeps "occluded" meaningful: a road point behind the 4 mm step of a lane
    marking, or a wall point behind the wall's own corner, is not an occlusion artifact. A LiDAR point on
    a moving car lies where the car was when the laser fired: at ``time`` it may be occluded or not."""
    d = points - origin
    dist = np.linalg.norm(d, axis=1)
    hit = caster.cast(origin, d, time)
    return hit.t * dist >= dist * (1 - rel_tol) - tol


def rect0_pose(T_world_velo: np.ndarray, calib: Calibration) -> np.ndarray:
    """(4, 4) world pose of the rectified camera-0 frame given the Velodyne pose."""
    return T_world_velo @ invert_rigid(calib.T_rect0_velo)
