"""Depth targets of one stereo frame at the original resolution, for each source.

- ``annotated``: KITTI's annotated maps (Uhrig et al.), read as they are.
- ``raw``: the frame's Velodyne scan projected into cams 2 and 3 with
  :func:`kittiprep.project.frame.project_frame`, motion-compensated where configured.
- ``filtered``: ``raw`` minus the points an occlusion filter flags at the original
  resolution (where it was tuned): by default the scan method of
  ``kittiprep project --filter-occlusions`` (:func:`kittiprep.geometry.occlusion.flag_occluded_scan`),
  or the map-only window method (:func:`kittiprep.geometry.occlusion.filter_occluded`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kittiprep.geometry.occlusion import filter_occluded, flag_occluded_scan
from kittiprep.io.images import read_depth_png
from kittiprep.project.frame import project_frame
from kittiprep.project.inputs import DriveInputs

CAMS = (2, 3)


@dataclass(frozen=True)
class LidarSpec:
    """How the raw and filtered sources are made.

    Attributes:
        deskew: motion-compensate the sweep (resolved per drive).
        velocity_model: see :func:`kittiprep.project.frame.sweep_motion`.
        occlusion: the filter, ``"scan"`` or ``"window"``, or None for ``raw``.
        window: ``(kernel, threshold, relative)`` of the window method.
    """

    deskew: bool
    velocity_model: str
    occlusion: str | None = None
    window: tuple[int, float, float] | None = None


def annotated_targets(paths: tuple[Path, Path], size: tuple[int, int]) -> dict[int, np.ndarray]:
    """The annotated maps of cams 2 and 3.

    Args:
        paths: the two uint16 PNGs.
        size: expected ``(width, height)``.

    Returns:
        ``{cam: (H0, W0) float32 depth}``, 0 = no target.

    Raises:
        KittiFormatError: a map is missing, unreadable or of another size.
    """
    return {cam: read_depth_png(path, size) for cam, path in zip(CAMS, paths)}


def lidar_targets(inputs: DriveInputs, frame: int, spec: LidarSpec) -> tuple[dict[int, np.ndarray], dict]:
    """Projected (and optionally filtered) raw LiDAR of one frame.

    Returns:
        ``({cam: (H0, W0) float32 depth}, details)`` where ``details`` records the scan size,
        whether it was deskewed, and how many pixels the occlusion filter emptied.

    Raises:
        KittiFormatError: a bad scan, OXTS packet or timestamp.
    """
    scan = inputs.scan(frame)
    motion = inputs.motion(frame, spec.velocity_model) if spec.deskew else None
    details: dict = {"points": int(len(scan)), "deskew": bool(spec.deskew)}
    if spec.occlusion is None:
        return project_frame(scan, inputs.calib, CAMS, motion), details
    if spec.occlusion == "scan":
        flagged_maps = flag_occluded_scan(scan, inputs.calib, CAMS, motion)
        maps = {cam: np.where(flags, np.float32(0.0), depth) for cam, (depth, flags) in flagged_maps.items()}
        details["occlusion_flagged"] = [int(np.count_nonzero(flagged_maps[cam][1])) for cam in CAMS]
        return maps, details
    if spec.window is None:
        raise ValueError("LidarSpec: the window method needs its (kernel, threshold, relative)")
    maps = project_frame(scan, inputs.calib, CAMS, motion)
    flagged = []
    for cam in CAMS:
        kept = filter_occluded(maps[cam], *spec.window)
        flagged.append(int(np.count_nonzero(maps[cam]) - np.count_nonzero(kept)))
        maps[cam] = kept
    details["occlusion_flagged"] = flagged
    return maps, details
