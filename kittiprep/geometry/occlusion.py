"""Annotation-free flagging of occlusion artifacts in projected raw LiDAR maps.

The LiDAR sits behind and above the cameras, so it sees surfaces they cannot: far points
project among near ones. The *window* method flags a point when one within ``k x k`` pixels is
nearer by more than ``threshold + relative * depth`` m; the *scan* method casts the ray from
the camera to each point against the scan's own surface (:mod:`kittiprep.geometry.scan_mesh`).
Defaults chosen by ``bench/studies/occlusion_filter.py``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict

import cv2
import numpy as np

from kittiprep.calibration import Calibration
from kittiprep.geometry import scan_mesh
from kittiprep.geometry.projection import depth_map_from_projection, project_to_camera
from kittiprep.geometry.scan_mesh import MeshParams, camera_centre, hidden_from, skirts, split_continuous, surface_scene
from kittiprep.geometry.sweep import SweepMotion, max_shift, near_view
from kittiprep.geometry.transforms import as_points
from kittiprep.io.layout import COLOR_CAMS

DEFAULT_KERNEL = 5
DEFAULT_THRESHOLD = 0.3
DEFAULT_RELATIVE = 0.05
# The scan method's default: the window's flags (SCAN_*) confirmed by the full-skirt surface
# (VETO), plus whatever the bare surface hides (SURE).
SCAN_KERNEL = 5
SCAN_THRESHOLD = 0.5
SCAN_RELATIVE = 0.05
DEFAULT_SURE = MeshParams(edge_ratio=0.05, skirt=0.0)
DEFAULT_VETO = MeshParams(edge_ratio=0.05, skirt=1.0)
NO_DESKEW_MARGIN = 0.5  # m around the views when the scan is not deskewed


def flag_occluded(
    depth: np.ndarray,
    kernel: int = DEFAULT_KERNEL,
    threshold: float = DEFAULT_THRESHOLD,
    relative: float = DEFAULT_RELATIVE,
) -> np.ndarray:
    """(H, W) bool: the window method's flags on an (H, W) depth map (m, 0 = empty)."""
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth: expected (H, W), got shape {depth.shape}")
    if kernel < 1 or kernel % 2 == 0:
        raise ValueError(f"kernel: expected an odd size >= 1, got {kernel}")
    filled = np.where(depth > 0, depth, np.inf).astype(np.float32)  # the nearest in each window, inf where none
    nearest = cv2.erode(filled, np.ones((kernel, kernel), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=np.inf)
    return (depth > 0) & (depth - nearest > threshold + relative * depth)


def filter_occluded(
    depth: np.ndarray,
    kernel: int = DEFAULT_KERNEL,
    threshold: float = DEFAULT_THRESHOLD,
    relative: float = DEFAULT_RELATIVE,
) -> np.ndarray:
    """A copy of ``depth`` with the window method's flagged pixels emptied."""
    out = np.array(depth, dtype=np.float32, copy=True)
    out[flag_occluded(depth, kernel, threshold, relative)] = 0.0
    return out


def view_mesh(
    points: np.ndarray, calib: Calibration, cams: tuple[int, ...], motion: SweepMotion | None
) -> tuple[np.ndarray, np.ndarray]:
    """``(xyz, triangles)``: the raw scan's points near the views, deskewed as
    :func:`~kittiprep.lidar_maps.project_frame` does, zipped into rings found in the raw order."""
    points = as_points(points)
    ring, _, azimuth = scan_mesh.scan_rings(points)
    near = near_view(points, calib, cams, max_shift(points, motion) if motion is not None else NO_DESKEW_MARGIN)
    sub = np.take(points, near, axis=0)
    xyz = (sub if motion is None else motion.deskew(sub))[:, :3].astype(np.float64)
    return xyz, scan_mesh.zip_rings(ring[near], azimuth[near], scan_mesh.elevation_of(xyz))


def camera_points(xyz: np.ndarray, calib: Calibration, cam: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(depth, filled, targets)``: the (H, W) z-buffered map, the (F,) flat indices of its
    filled pixels and the (F, 3) point that won each."""
    uv, z, keep = project_to_camera(xyz, calib.P_velo_to_image(cam))
    depth, winner = depth_map_from_projection(uv, z, *calib.image_size)
    filled = np.flatnonzero(winner.ravel() >= 0)
    return depth, filled, xyz[keep[winner.ravel()[filled]]]


def scan_occlusion_maps(
    points: np.ndarray,
    calib: Calibration,
    cams: Iterable[int],
    motion: SweepMotion | None,
    surfaces: Iterable[MeshParams] = (DEFAULT_SURE, DEFAULT_VETO),
) -> dict[int, tuple[np.ndarray, list[np.ndarray]]]:
    """``{cam: (depth, [hidden, ...])}``: the raw scan's (H, W) float32 map as
    :func:`~kittiprep.lidar_maps.project_frame` makes it and, per surface, (H, W) bool hidden pixels."""
    cams, surfaces = tuple(cams), tuple(surfaces)
    xyz, triangles = view_mesh(points, calib, cams, motion)
    splits: dict = {}  # the continuity test, shared by surfaces with the same parameters
    scenes = []
    for p in surfaces:
        key = (p.edge_ratio, p.min_edge, p.max_angle)
        continuous, broken = splits[key] = splits.get(key) or split_continuous(xyz, triangles, p)
        scenes.append(surface_scene(xyz, continuous, skirts(xyz, broken, p)))
    out = {}
    for cam in cams:
        depth, filled, targets = camera_points(xyz, calib, cam)
        hidden = []
        for scene, p in zip(scenes, surfaces):
            flags = np.zeros(depth.size, dtype=bool)
            flags[filled] = hidden_from(scene, camera_centre(calib, cam), targets, p)
            hidden.append(flags.reshape(depth.shape))
        out[cam] = (depth, hidden)
    return out


def combine_flags(depth: np.ndarray, sure: np.ndarray, veto: np.ndarray) -> np.ndarray:
    """The default scan method: ``sure | (window & veto)``, all (H, W) bool (the window with ``SCAN_*``)."""
    return sure | (_scan_window(depth) & veto)


def _scan_window(depth: np.ndarray) -> np.ndarray:
    return flag_occluded(depth, SCAN_KERNEL, SCAN_THRESHOLD, SCAN_RELATIVE)


def flag_occluded_scan(
    points: np.ndarray, calib: Calibration, cams: Iterable[int] = COLOR_CAMS, motion: SweepMotion | None = None
) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """``{cam: (depth, flags)}``: :func:`scan_occlusion_maps` then :func:`combine_flags`, faster: the
    surfaces share their continuity test and the veto's skirts are cast for the window's flags only."""
    cams = tuple(cams)
    xyz, triangles = view_mesh(points, calib, cams, motion)
    continuous, broken = split_continuous(xyz, triangles, DEFAULT_VETO)
    sure_scene = surface_scene(xyz, continuous, skirts(xyz, broken, DEFAULT_SURE))
    # The veto surface is the sure one plus its skirts: only the skirts are left to test.
    skirt_scene = None
    out = {}
    for cam in cams:
        depth, filled, targets = camera_points(xyz, calib, cam)
        centre = camera_centre(calib, cam)
        flags = np.zeros(depth.size, dtype=bool)
        flags[filled] = hidden_from(sure_scene, centre, targets, DEFAULT_SURE)
        ask = np.flatnonzero(_scan_window(depth).ravel()[filled] & ~flags[filled])
        if ask.size:
            if skirt_scene is None:
                skirt_scene = surface_scene(xyz[:0], continuous[:0], skirts(xyz, broken, DEFAULT_VETO))
            flags[filled[ask]] = hidden_from(skirt_scene, centre, targets[ask], DEFAULT_VETO)
        out[cam] = (depth, flags.reshape(depth.shape))
    return out


def filter_occluded_scan_maps(
    points: np.ndarray, calib: Calibration, cams: Iterable[int] = COLOR_CAMS, motion: SweepMotion | None = None
) -> dict[int, np.ndarray]:
    """``{cam: (H, W) float32 depth}`` of :func:`flag_occluded_scan`, flagged points emptied."""
    return {
        cam: np.where(flags, np.float32(0.0), depth)
        for cam, (depth, flags) in flag_occluded_scan(points, calib, cams, motion).items()
    }


def scan_filter_meta() -> dict:
    window = {"method": "scan", "kernel": SCAN_KERNEL, "threshold": SCAN_THRESHOLD, "relative": SCAN_RELATIVE}
    return window | {"sure": asdict(DEFAULT_SURE), "veto": asdict(DEFAULT_VETO), "rule": "sure | (window & veto)"}
