"""Scoring occlusion filters against labelled maps: the synthetic world's truth and the annotated maps.

A filter maps a :class:`LabelledMap` to the (H, W) bool pixels it flags as occlusion artifacts;
:func:`score` pools its precision and recall over maps (labels: :mod:`kittiprep.audit.labels`).
The defaults of :mod:`kittiprep.geometry.occlusion` were chosen with these scores.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kittiprep.agreement import THRESHOLD
from kittiprep.audit.labels import annotated_pixel_truth, load_visibility, precision_recall, synthetic_pixel_truth
from kittiprep.calibration import Calibration
from kittiprep.geometry.sweep import DEFAULT_VELOCITY_MODEL
from kittiprep.io.images import read_depth_png
from kittiprep.io.layout import COLOR_CAMS, DepthMaps, truth_depth_path
from kittiprep.lidar_maps import SweepMotion, project_frame
from kittiprep.raw_drive import open_drive

CLEAR = 0.2  # an artifact farther than this fraction beyond the surface seen is "clear"


@dataclass(frozen=True)
class LabelledMap:
    """A raw (H, W) map with (H, W) bool labels: ``artifact``, where they hold (``scored``) and the
    ``clear`` artifacts (farther than ``CLEAR`` beyond the surface seen); ``scan``, ``calib``, ``cam``,
    ``motion``: what made it (for the filters that need the scan)."""

    depth: np.ndarray
    K: np.ndarray
    artifact: np.ndarray
    scored: np.ndarray
    clear: np.ndarray | None = None
    scan: np.ndarray | None = None
    calib: Calibration | None = None
    cam: int = 2
    motion: SweepMotion | None = None


def synthetic_maps(
    drive: Path, truth: Path, frames: Iterable[int], cams: Iterable[int] = COLOR_CAMS, threshold: float = THRESHOLD
) -> list[LabelledMap]:
    """Deskewed raw maps of a synthetic drive, labelled by the truth: a pixel is an artifact when its
    point is hidden from the camera and deeper than the true depth at the pixel centre by more than
    ``threshold``. A hidden point matching the true depth (the ray through the pixel centre passes
    beside the occluder's silhouette) is ambiguous at pixel resolution and is not scored."""
    inputs, _ = open_drive(drive, tuple(cams), True)
    out = []
    for frame in frames:
        scan, motion = inputs.scan(frame), inputs.motion(frame, DEFAULT_VELOCITY_MODEL)
        for cam in cams:
            depth, occluded = synthetic_pixel_truth(scan, load_visibility(truth, frame, cam), inputs.calib, cam, motion)
            true_depth = read_depth_png(truth_depth_path(truth.parent, truth.name, cam, frame), inputs.calib.image_size)
            beyond = (true_depth == 0) | (depth > true_depth * (1 + threshold))
            farther = (depth > 0) & beyond
            clear = occluded & (depth > 0) & ((true_depth == 0) | (depth > true_depth * (1 + CLEAR)))
            labels = (occluded & farther, (depth > 0) & ~(occluded & ~farther), clear)
            out.append(LabelledMap(depth, inputs.calib.K(cam), *labels, scan, inputs.calib, cam, motion))
    return out


def real_maps(
    drive: Path, annotated: Path, frame: int, cams: Iterable[int] = COLOR_CAMS, threshold: float = THRESHOLD
) -> list[LabelledMap]:
    """Deskewed raw maps of a real frame, labelled by its annotated maps (scored on the overlap)."""
    inputs, deskew = open_drive(drive, tuple(cams), None)
    motion = inputs.motion(frame, DEFAULT_VELOCITY_MODEL) if deskew else None
    scan = inputs.scan(frame)
    maps = project_frame(scan, inputs.calib, tuple(cams), motion)
    out = []
    for cam in cams:
        ann = read_depth_png(DepthMaps(annotated).path(cam, frame), inputs.calib.image_size)
        artifact, scored = annotated_pixel_truth(maps[cam], ann, threshold)
        clear = artifact & (maps[cam] > ann * (1 + CLEAR))
        labels = (artifact, scored, clear)
        out.append(LabelledMap(maps[cam], inputs.calib.K(cam), *labels, scan, inputs.calib, cam, motion))
    return out


def score(filter_fn: Callable[[LabelledMap], np.ndarray], maps: list[LabelledMap]) -> tuple[float, float, int]:
    """Precision and recall pooled over ``maps``, and the number of true artifacts."""
    if not maps:
        raise ValueError("score: expected at least one labelled map, got none")
    flags = np.concatenate([filter_fn(m)[m.scored] for m in maps])
    truth = np.concatenate([m.artifact[m.scored] for m in maps])
    return precision_recall(flags, truth, np.ones_like(truth))


def clear_recall(filter_fn: Callable[[LabelledMap], np.ndarray], maps: list[LabelledMap]) -> float:
    """Recall over the clear artifacts of ``maps`` (those with ``clear`` set)."""
    hits = [filter_fn(m)[m.clear & m.scored] for m in maps if m.clear is not None]
    hits = np.concatenate(hits) if hits else np.zeros(0, dtype=bool)
    return float(hits.mean()) if hits.size else float("nan")
