"""Scoring annotation-free occlusion filters (used by ``bench/occlusion_filter.py`` and the filter's tests).

Candidates:

- ``window``: :func:`kittiprep.geometry.occlusion.flag_occluded` (a point is occluded
  when a point in the k x k window is nearer by more than t + r * depth);
- ``hpr``: open3d's hidden point removal (Katz et al.) from the camera centre, with
  the radius a multiple of the cloud's extent;
- ``mesh``: the ray from the camera to the point hits the scan's own surface
  (:mod:`kittiprep.geometry.scan_mesh`; e = continuity edge ratio, s = skirt fraction);
- ``window & mesh | mesh``: the window's flags confirmed by a surface with wide skirts,
  plus what a bare surface hides (:func:`kittiprep.geometry.occlusion.combine_flags`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kittiprep.calibration import Calibration
from kittiprep.geometry.occlusion import flag_occluded, scan_occlusion_maps
from kittiprep.geometry.scan_mesh import MeshParams
from kittiprep.io.images import read_depth_png
from kittiprep.io.layout import DepthMaps, truth_depth_path
from kittiprep.lidar_maps import SweepMotion, project_frame
from kittiprep.raw_drive import open_drive

from .labels import annotated_pixel_truth, load_visibility, precision_recall, synthetic_pixel_truth

CLEAR = 0.2  # an artifact farther than this fraction beyond the surface seen is "clear"


@dataclass(frozen=True)
class LabelledMap:
    """A raw map with the pixels to score, and which of them are occlusion artifacts.

    Attributes:
        depth: (H, W) raw map; K: (3, 3) intrinsics.
        artifact, scored: (H, W) bool labels and where they hold.
        clear: (H, W) bool, the artifacts farther than ``CLEAR`` beyond the surface seen.
        scan, calib, cam, motion: what made ``depth`` (for the filters that need the scan).
    """

    depth: np.ndarray
    K: np.ndarray
    artifact: np.ndarray
    scored: np.ndarray
    clear: np.ndarray | None = None
    scan: np.ndarray | None = None
    calib: Calibration | None = None
    cam: int = 2
    motion: SweepMotion | None = None


def synthetic_maps(drive: Path, truth: Path, frames: Iterable[int], cams: Iterable[int] = (2, 3), threshold: float = 0.05) -> list[LabelledMap]:
    """Deskewed raw maps of a synthetic drive, labelled by the truth.

    A pixel is an artifact when its point is hidden from the camera (ray-level truth)
    and its depth exceeds the true depth at the pixel centre by more than
    ``threshold``. A hidden point that matches the pixel's true depth (the camera ray
    through the pixel centre passes beside the occluder's silhouette) is ambiguous at
    pixel resolution and is not scored.
    """
    inputs, _ = open_drive(drive, tuple(cams), True)
    out = []
    for frame in frames:
        scan, motion = inputs.scan(frame), inputs.motion(frame, "forward")
        for cam in cams:
            depth, occluded = synthetic_pixel_truth(scan, load_visibility(truth, frame, cam), inputs.calib, cam, motion)
            true_depth = read_depth_png(truth_depth_path(truth.parent, truth.name, cam, frame), inputs.calib.image_size)
            beyond = (true_depth == 0) | (depth > true_depth * (1 + threshold))
            farther = (depth > 0) & beyond
            clear = occluded & (depth > 0) & ((true_depth == 0) | (depth > true_depth * (1 + CLEAR)))
            out.append(LabelledMap(depth, inputs.calib.K(cam), occluded & farther, (depth > 0) & ~(occluded & ~farther), clear, scan, inputs.calib, cam, motion))
    return out


def real_maps(drive: Path, annotated: Path, frame: int, cams: Iterable[int] = (2, 3), threshold: float = 0.05) -> list[LabelledMap]:
    """Deskewed raw maps of a real frame, labelled by its annotated maps (scored on the overlap)."""
    inputs, deskew = open_drive(drive, tuple(cams), None)
    motion = inputs.motion(frame, "forward") if deskew else None
    scan = inputs.scan(frame)
    maps = project_frame(scan, inputs.calib, tuple(cams), motion)
    out = []
    for cam in cams:
        ann = read_depth_png(DepthMaps(annotated).path(cam, frame), inputs.calib.image_size)
        artifact, scored = annotated_pixel_truth(maps[cam], ann, threshold)
        clear = artifact & (maps[cam] > ann * (1 + CLEAR))
        out.append(LabelledMap(maps[cam], inputs.calib.K(cam), artifact, scored, clear, scan, inputs.calib, cam, motion))
    return out


def hpr_flags(depth: np.ndarray, K: np.ndarray, radius_factor: float) -> np.ndarray:
    """Pixels whose points open3d's hidden point removal finds hidden from the camera."""
    import open3d as o3d

    rows, cols = np.nonzero(depth > 0)
    z = depth[rows, cols].astype(np.float64)
    xyz = np.stack([(cols - K[0, 2]) * z / K[0, 0], (rows - K[1, 2]) * z / K[1, 1], z], 1)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    extent = float(np.linalg.norm(xyz.max(0) - xyz.min(0)))
    _, visible = cloud.hidden_point_removal([0.0, 0.0, 0.0], extent * radius_factor)
    hidden = np.ones(len(z), dtype=bool)
    hidden[np.asarray(visible)] = False
    flags = np.zeros(depth.shape, dtype=bool)
    flags[rows[hidden], cols[hidden]] = True
    return flags


class SurfaceFlags:
    """Memo of the scan method's flags: every surface of ``params`` for a map, computed in one pass."""

    def __init__(self, params: Iterable[MeshParams]):
        self.params = tuple(dict.fromkeys(params))
        self._done: dict[int, tuple[LabelledMap, dict[MeshParams, np.ndarray]]] = {}

    def __call__(self, m: LabelledMap, params: MeshParams) -> np.ndarray:
        """(H, W) bool: the pixels of ``m`` whose points the surface built with ``params`` hides."""
        if m.scan is None or m.calib is None:
            raise ValueError("the scan method needs the map's scan and calibration (LabelledMap.scan, .calib)")
        if id(m) not in self._done:  # the map is kept with its flags, so its id is not reused
            _, hidden = scan_occlusion_maps(m.scan, m.calib, (m.cam,), m.motion, self.params)[m.cam]
            self._done[id(m)] = (m, dict(zip(self.params, hidden)))
        return self._done[id(m)][1][params]


def mesh_name(p: MeshParams) -> str:
    return f"mesh e={p.edge_ratio:g} s={p.skirt:g}"


def candidates() -> dict[str, Callable[[LabelledMap], np.ndarray]]:
    """The filters scored, by name."""
    out: dict[str, Callable[[LabelledMap], np.ndarray]] = {}
    for k in (3, 5, 7, 9):
        for t in (0.1, 0.3, 0.5, 1.0):
            for r in (0.0, 0.02, 0.05, 0.1):
                out[f"window k={k} t={t} r={r}"] = lambda m, k=k, t=t, r=r: flag_occluded(m.depth, k, t, r)
    for f in (100.0, 1000.0, 3000.0, 10000.0):
        out[f"hpr radius={f:g}x"] = lambda m, f=f: hpr_flags(m.depth, m.K, f)
    surfaces = [MeshParams(edge_ratio=e, skirt=s) for e in (0.05, 0.1) for s in (0.0, 0.5, 0.6, 0.75, 0.9, 1.0)]
    flags = SurfaceFlags(surfaces)
    for p in surfaces:
        out[mesh_name(p)] = lambda m, p=p: flags(m, p)
    for e in (0.05, 0.1):
        for t in (0.3, 0.5):
            for r in (0.02, 0.05):
                for veto in (0.9, 1.0):
                    for sure in (0.0, 0.5):
                        pv, ps = MeshParams(edge_ratio=e, skirt=veto), MeshParams(edge_ratio=e, skirt=sure)
                        name = f"window k=5 t={t} r={r} & {mesh_name(pv)} | s={sure:g}"
                        out[name] = lambda m, t=t, r=r, pv=pv, ps=ps: (flag_occluded(m.depth, 5, t, r) & flags(m, pv)) | flags(m, ps)
    return out


def score(filter_fn: Callable[[LabelledMap], np.ndarray], maps: list[LabelledMap]) -> tuple[float, float, int]:
    """Precision and recall pooled over ``maps``, and the number of true artifacts."""
    flags = np.concatenate([filter_fn(m)[m.scored] for m in maps])
    truth = np.concatenate([m.artifact[m.scored] for m in maps])
    return precision_recall(flags, truth, np.ones_like(truth))


def clear_recall(filter_fn: Callable[[LabelledMap], np.ndarray], maps: list[LabelledMap]) -> float:
    """Recall over the clear artifacts of ``maps`` (those with ``clear`` set)."""
    hits = [filter_fn(m)[m.clear & m.scored] for m in maps if m.clear is not None]
    hits = np.concatenate(hits) if hits else np.zeros(0, dtype=bool)
    return float(hits.mean()) if hits.size else float("nan")
