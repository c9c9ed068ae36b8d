"""Occlusion of LiDAR points from a camera, by ray casting the scan's own surface.

The scan is a spiral of rings (one per laser, top first); each ring is zipped to the next
one down into a triangle strip. Only *continuous* triangles (longest edge under
``max(min_edge, edge_ratio * nearest range)``, corners within ``max_angle``) are surface.
A point is hidden when the ray from the camera to it hits the surface more than
``max(margin, margin_ratio * distance)`` before it. A *skirt* stands in for the unknown
strip beyond a silhouette: each discontinuous triangle rebuilt at its nearest corner's
range, a fraction ``skirt`` of the way across the gap. Where rings start (the *seam*:
azimuth 0 in KITTI's ``.bin``, +-pi in the synthetic scanner) is found from the data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from kittiprep.calibration import Calibration, invert_rigid
from kittiprep.geometry.transforms import as_points

N_COLUMNS = 2000  # azimuth bins per turn (0.18 deg, the spacing of the HDL-64E at 10 Hz)
MIN_SEAM_STEP = np.radians(0.1)  # mean elevation step per ring at a seam (measured: 0.29 deg real, 0.35 synthetic)


@dataclass(frozen=True)
class MeshParams:
    """How the surface is built and when a point counts as hidden (module doc; lengths in m,
    ``max_angle`` in deg). Defaults measured on the synthetic truth: ``bench/results/audit.md``."""

    edge_ratio: float = 0.1
    min_edge: float = 0.3
    max_angle: float = 1.0
    skirt: float = 0.6
    margin: float = 0.1
    margin_ratio: float = 0.03


def spiral_azimuth(points: np.ndarray) -> np.ndarray:
    """(N,) float64 azimuth of (N, >=2) points unwrapped along the scan order (each decrease adds a turn)."""
    points = as_points(points, 2)
    az = np.arctan2(points[:, 1], points[:, 0]).astype(np.float64)
    turns = np.zeros(len(az))
    np.cumsum(np.diff(az) < 0, out=turns[1:])
    return az + 2.0 * np.pi * turns


def elevation_of(points: np.ndarray) -> np.ndarray:
    """(N,) elevation (rad) of (N, 3+) points."""
    xyz = np.asarray(points)
    return np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1]))


def ring_seam(points: np.ndarray, spiral: np.ndarray | None = None) -> float:
    """Azimuth (rad, in [-pi, pi)) where the raw scan passes from one laser to the next: the pair of
    adjacent bins where the elevation steps between close consecutive points add up most, refined
    to their median; -pi where the steps are under ``MIN_SEAM_STEP`` per ring."""
    spiral = spiral_azimuth(points) if spiral is None else spiral
    width = 2.0 * np.pi / N_COLUMNS
    close = np.flatnonzero(np.diff(spiral) < 2.0 * width)
    if close.size == 0:
        return -np.pi
    elevation = elevation_of(points)
    step = np.clip(elevation[close + 1] - elevation[close], -0.05, 0.05)  # a bad point weighs at most 3 deg
    between = np.mod(0.5 * (spiral[close] + spiral[close + 1]) + np.pi, 2.0 * np.pi) - np.pi
    bins = np.minimum(((between + np.pi) / width).astype(np.int64), N_COLUMNS - 1)
    total = np.bincount(bins, weights=step, minlength=N_COLUMNS)
    both = total + np.roll(total, -1)
    best = int(np.argmax(np.abs(both)))
    turns = (spiral[-1] - spiral[0]) / (2.0 * np.pi)
    if abs(both[best]) < MIN_SEAM_STEP * max(turns, 1.0):
        return -np.pi
    there = ((bins == best) | (bins == (best + 1) % N_COLUMNS)) & (np.sign(step) == np.sign(both[best]))
    centre = -np.pi + (best + 1) * width
    offset = np.mod(between[there] - centre + np.pi, 2.0 * np.pi) - np.pi  # no wrap inside the median
    return float(np.mod(centre + np.median(offset) + np.pi, 2.0 * np.pi) - np.pi)


def scan_rings(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(ring, column, azimuth)`` of (N, 3+) raw points in ``.bin`` order (before deskewing): (N,)
    int64 ring from 0, int64 bin in ``[0, N_COLUMNS)`` from -pi, float64 azimuth in [-pi, pi)."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0)
    spiral = spiral_azimuth(points)
    turn = np.floor((spiral - ring_seam(points, spiral)) / (2.0 * np.pi)).astype(np.int64)
    from_back = np.mod(spiral + np.pi, 2.0 * np.pi)
    column = np.minimum((from_back * (N_COLUMNS / (2.0 * np.pi))).astype(np.int64), N_COLUMNS - 1)
    return turn - turn[0], column, from_back - np.pi


def zip_rings(ring: np.ndarray, azimuth: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    """(T, 3) int64 triangles joining each ring (ordered by median elevation) to the next one down:
    merged by azimuth, each point closes a triangle with the previous point of its own ring and
    the latest of the other. The strip is cut at +-pi."""
    labels, ring_index = np.unique(ring, return_inverse=True)
    if len(labels) < 2:
        return np.zeros((0, 3), dtype=np.int64)
    by_ring = np.argsort(ring_index, kind="stable")
    starts = np.searchsorted(ring_index[by_ring], np.arange(len(labels)))
    medians = np.array([np.median(part) for part in np.split(elevation[by_ring], starts[1:])])
    level = np.argsort(np.argsort(-medians, kind="stable"))[ring_index]  # 0 = top ring
    # Every point joins pair `level` as its upper side (0) and pair `level - 1` as its lower side (1).
    n = len(ring)
    point, pair, side = np.tile(np.arange(n), 2), np.concatenate([level, level - 1]), np.repeat([0, 1], n)
    use = (pair >= 0) & (pair < len(labels) - 1)
    point, pair, side = point[use], pair[use], side[use]
    merged = np.argsort(pair * 8.0 + (np.asarray(azimuth, dtype=np.float64)[point] + np.pi))  # azimuth + pi < 8
    point, pair, side = point[merged], pair[merged], side[merged]
    pos = np.arange(len(point))
    first = np.concatenate([[True], pair[1:] != pair[:-1]])
    group_start = np.maximum.accumulate(np.where(first, pos, 0))
    last = [np.maximum.accumulate(np.where(side == s, pos, -1)) for s in (0, 1)]
    k = pos[1:]
    own = side[k] == 0
    same = np.where(own, last[0][k - 1], last[1][k - 1])
    other = np.where(own, last[1][k - 1], last[0][k - 1])
    ok = (same >= group_start[k]) & (other >= group_start[k])
    return np.stack([point[same[ok]], point[k[ok]], point[other[ok]]], 1)


def split_continuous(xyz: np.ndarray, triangles: np.ndarray, params: MeshParams) -> tuple[np.ndarray, np.ndarray]:
    """``(continuous, discontinuous)`` triangles; those spanning more than ``max_angle`` are in neither."""
    cols = np.ascontiguousarray(np.asarray(xyz, dtype=np.float32).T)  # (3, N): gathers by column are cheap
    ranges = np.sqrt(cols[0] ** 2 + cols[1] ** 2 + cols[2] ** 2)
    units = cols / np.maximum(ranges, 1e-6)
    corner = [[np.take(axis, idx) for axis in cols] for idx in triangles.T]
    ray = [[np.take(axis, idx) for axis in units] for idx in triangles.T]
    edge2 = np.zeros(len(triangles), dtype=np.float32)
    chord2 = np.zeros(len(triangles), dtype=np.float32)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        np.maximum(edge2, sum((corner[i][d] - corner[j][d]) ** 2 for d in range(3)), out=edge2)
        np.maximum(chord2, sum((ray[i][d] - ray[j][d]) ** 2 for d in range(3)), out=chord2)
    nearest = np.take(ranges, triangles).min(axis=1)
    narrow = chord2 <= (2.0 * np.sin(np.radians(params.max_angle) / 2.0)) ** 2  # chord between unit rays
    smooth = edge2 <= np.maximum(params.min_edge, params.edge_ratio * nearest) ** 2
    return triangles[narrow & smooth], triangles[narrow & ~smooth]


def skirts(xyz: np.ndarray, triangles: np.ndarray, params: MeshParams) -> np.ndarray:
    """(S, 3, 3) skirts of discontinuous triangles: each far corner moved along its ray to the nearest
    corner's range, then ``1 - skirt`` of the way back to that corner."""
    if params.skirt <= 0 or len(triangles) == 0:
        return np.zeros((0, 3, 3))
    corners = np.asarray(xyz, dtype=np.float64)[triangles]
    ranges = np.linalg.norm(corners, axis=2)
    pick = np.arange(len(corners)), ranges.argmin(1)
    near_range, near = ranges[pick], corners[pick]
    tolerance = np.maximum(params.min_edge, params.edge_ratio * near_range)
    far = ranges > (near_range + tolerance)[:, None]
    at_near_range = corners * (near_range[:, None] / np.maximum(ranges, 1e-9))[:, :, None]
    moved = (1.0 - params.skirt) * near[:, None, :] + params.skirt * at_near_range
    return np.where(far[:, :, None], moved, corners)[far.any(1)]


def raycasting_scene(vertices: np.ndarray, triangles: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    """An open3d ray-casting scene of one triangle mesh ((V, 3) vertices, (T, 3) indices)."""
    scene = o3d.t.geometry.RaycastingScene()
    if len(triangles):
        scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(vertices, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(triangles, dtype=np.uint32)),
        )
    return scene


def surface_scene(xyz: np.ndarray, continuous: np.ndarray, corners: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    """The scene of the (T, 3) ``continuous`` triangles of (N, 3+) ``xyz`` and the (S, 3, 3) skirt ``corners``."""
    extra = np.asarray(corners).reshape(-1, 3)
    own = len(xyz) + np.arange(len(extra)).reshape(-1, 3)
    vertices = np.concatenate([np.asarray(xyz)[:, :3], extra])
    return raycasting_scene(vertices, np.concatenate([continuous, own]).astype(np.int64))


def hidden_from(
    scene: o3d.t.geometry.RaycastingScene, origin: np.ndarray, targets: np.ndarray, params: MeshParams = MeshParams()
) -> np.ndarray:
    """(M,) bool: the scene hides (M, 3) ``targets`` from (3,) ``origin``."""
    if len(targets) == 0:
        return np.zeros(0, dtype=bool)
    rays = np.empty((len(targets), 6), dtype=np.float32)
    rays[:, :3] = origin
    rays[:, 3:] = np.asarray(targets)[:, :3] - np.asarray(origin)  # t_hit in units of the distance to the point
    t_hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
    distance = np.linalg.norm(rays[:, 3:].astype(np.float64), axis=1)
    return t_hit * distance < distance - np.maximum(params.margin, params.margin_ratio * distance)


def camera_centre(calib: Calibration, cam: int) -> np.ndarray:
    """(3,) centre of rectified camera ``cam`` in the Velodyne frame."""
    return invert_rigid(calib.T_cam_velo(cam))[:3, 3]


def flag_occluded_points(
    points: np.ndarray, calib: Calibration, cam: int, params: MeshParams = MeshParams()
) -> np.ndarray:
    """(N,) bool: the raw scan's own surface hides each of its (N, 3+) points from camera ``cam``."""
    ring, _, azimuth = scan_rings(points)
    xyz = np.asarray(points)[:, :3].astype(np.float64)
    continuous, broken = split_continuous(xyz, zip_rings(ring, azimuth, elevation_of(xyz)), params)
    scene = surface_scene(xyz, continuous, skirts(xyz, broken, params))
    return hidden_from(scene, camera_centre(calib, cam), np.asarray(points)[:, :3], params)
