"""Scoring annotation-free occlusion filters (used by ``bench/occlusion_filter.py``).

Candidates:

- ``window``: :func:`kittiprep.geometry.occlusion.flag_occluded` (a point is occluded
  when a point in the k x k window is nearer by more than t + r * depth);
- ``hpr``: open3d's hidden point removal (Katz et al.) from the camera centre, with
  the radius a multiple of the cloud's extent.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kittiprep.audit.labels import annotated_pixel_truth, load_visibility, precision_recall, synthetic_pixel_truth
from kittiprep.geometry.occlusion import flag_occluded
from kittiprep.io.images import read_depth_png
from kittiprep.project.frame import project_frame
from kittiprep.project.inputs import open_drive


@dataclass(frozen=True)
class LabelledMap:
    """A raw map with the pixels to score, and which of them are occlusion artifacts."""

    depth: np.ndarray
    K: np.ndarray
    artifact: np.ndarray
    scored: np.ndarray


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
            true_depth = read_depth_png(truth / "depth" / f"image_0{cam}" / f"{frame:010d}.png", inputs.calib.image_size)
            farther = (depth > 0) & ((true_depth == 0) | (depth > true_depth * (1 + threshold)))
            out.append(LabelledMap(depth, inputs.calib.K(cam), occluded & farther, (depth > 0) & ~(occluded & ~farther)))
    return out


def real_maps(drive: Path, annotated: Path, frame: int, cams: Iterable[int] = (2, 3), threshold: float = 0.05) -> list[LabelledMap]:
    """Deskewed raw maps of a real frame, labelled by its annotated maps (scored on the overlap)."""
    inputs, deskew = open_drive(drive, tuple(cams), None)
    motion = inputs.motion(frame, "forward") if deskew else None
    maps = project_frame(inputs.scan(frame), inputs.calib, tuple(cams), motion)
    out = []
    for cam in cams:
        ann = read_depth_png(annotated / f"image_0{cam}" / f"{frame:010d}.png", inputs.calib.image_size)
        artifact, scored = annotated_pixel_truth(maps[cam], ann, threshold)
        out.append(LabelledMap(maps[cam], inputs.calib.K(cam), artifact, scored))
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


def candidates() -> dict[str, Callable[[LabelledMap], np.ndarray]]:
    """The filters scored, by name."""
    out: dict[str, Callable[[LabelledMap], np.ndarray]] = {}
    for k in (3, 5, 7, 9):
        for t in (0.1, 0.3, 0.5, 1.0):
            for r in (0.0, 0.02, 0.05, 0.1):
                out[f"window k={k} t={t} r={r}"] = lambda m, k=k, t=t, r=r: flag_occluded(m.depth, k, t, r)
    for f in (100.0, 1000.0, 3000.0, 10000.0):
        out[f"hpr radius={f:g}x"] = lambda m, f=f: hpr_flags(m.depth, m.K, f)
    return out


def score(filter_fn: Callable[[LabelledMap], np.ndarray], maps: list[LabelledMap]) -> tuple[float, float, int]:
    """Precision and recall pooled over ``maps``, and the number of true artifacts."""
    flags = np.concatenate([filter_fn(m)[m.scored] for m in maps])
    truth = np.concatenate([m.artifact[m.scored] for m in maps])
    return precision_recall(flags, truth, np.ones_like(truth))
