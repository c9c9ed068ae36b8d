"""Depth targets of one stereo frame at the original resolution, for each source.

- ``annotated``: KITTI's annotated maps (Uhrig et al.), read as they are.
- ``raw``: the frame's LiDAR maps in cams 2 and 3: projected here with
  :func:`kittiprep.lidar_maps.frame_maps` (motion-compensated where configured), or read
  from an earlier ``kittiprep project`` (or KITTI's ``velodyne_raw``) with ``--projected``.
- ``filtered``: ``raw`` minus the points an occlusion filter flags at the original
  resolution (where it was tuned), as the projection spec says.
- ``audited``: ``raw`` minus the pixels the audit classes ``farther`` than the annotated
  map (:mod:`kittiprep.agreement`): read from ``audit-occlusions``' flags, or classed here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError
from kittiprep import agreement
from kittiprep.cache.source import TargetSource
from kittiprep.io.images import read_depth_png
from kittiprep.io.layout import COLOR_CAMS, DepthMaps
from kittiprep.io.stage_files import projected_map_path, read_flags, read_projected
from kittiprep.lidar_maps import ProjectionSpec, frame_maps
from kittiprep.raw_drive import DriveInputs


@dataclass(frozen=True)
class LidarInputs:
    """Where one drive's LiDAR targets come from.

    Attributes:
        source: the target source (a LiDAR one).
        spec: how the maps are made (deskew resolved for this drive, or None when the
            projected maps do not say).
        inputs: the opened raw drive, to project here; None with ``projected``.
        projected: the maps to read instead of projecting.
        flags: the audit's flags (``audited`` with ``--flags``), else None.
    """

    source: TargetSource
    spec: ProjectionSpec
    inputs: DriveInputs | None = None
    projected: DepthMaps | None = None
    flags: DepthMaps | None = None

    def __post_init__(self) -> None:
        if not self.source.uses_lidar:
            raise ValueError(f"LidarInputs: expected a LiDAR source, got {self.source.name!r}")
        if self.source.projected != (self.projected is not None):
            raise ValueError(
                f"LidarInputs: source {self.source.name!r} projected={self.source.projected}, "
                f"but projected maps are {'given' if self.projected is not None else 'missing'}"
            )


def annotated_targets(paths: tuple[Path, Path], size: tuple[int, int]) -> dict[int, np.ndarray]:
    """``{cam: (H0, W0) float32 depth}`` (0 = no target) of cams 2 and 3 from their uint16 PNGs
    ``paths``, each of ``size`` ``(width, height)``.

    Raises:
        KittiFormatError: a map is missing, unreadable or of another size.
    """
    return {cam: read_depth_png(path, size) for cam, path in zip(COLOR_CAMS, paths)}


def lidar_targets(
    lidar: LidarInputs, frame: int, size: tuple[int, int], annotated: tuple[Path, Path] | None = None
) -> tuple[dict[int, np.ndarray], dict]:
    """LiDAR targets of one frame (raw, filtered or audited).

    Args:
        size: the calibration's ``(width, height)``.
        annotated: the annotated maps (``audited`` without flags: classed against them).

    Returns:
        ``({cam: (H0, W0) float32 depth}, details)``: ``details`` records the scan size and
        deskew (projected here) or the maps read, the pixels the occlusion filter emptied,
        and (``audited``) the pixels dropped as ``farther``.

    Raises:
        KittiFormatError: a bad scan, OXTS packet, timestamp, projected map or flag file,
            or flags that do not belong to the maps.
    """
    if lidar.projected is not None:
        maps = {cam: read_projected(lidar.projected, cam, frame, size) for cam in COLOR_CAMS}
        details: dict = {"maps": [str(projected_map_path(lidar.projected, cam, frame)) for cam in COLOR_CAMS]}
    else:
        assert lidar.inputs is not None
        maps, details = frame_maps(lidar.inputs, frame, lidar.spec, COLOR_CAMS)
    if not lidar.source.audited:
        return maps, details
    removed = []
    for i, cam in enumerate(COLOR_CAMS):
        if lidar.flags is not None:
            classes = read_flags(lidar.flags, cam, frame, size)
            if np.any((classes != agreement.EMPTY) & ~(maps[cam] > 0)):
                raise KittiFormatError(
                    lidar.flags.path(cam, frame),
                    "the flags class pixels without a LiDAR point: they were made from other maps",
                )
        else:
            if annotated is None:
                raise ValueError("lidar_targets: the audited source without flags needs the annotated maps")
            classes = agreement.compare_maps(maps[cam], read_depth_png(annotated[i], size))[1]
        farther = classes == agreement.FARTHER
        maps[cam] = np.where(farther, np.float32(0.0), maps[cam])
        removed.append(int(np.count_nonzero(farther)))
    details["audit_removed"] = removed
    return maps, details
