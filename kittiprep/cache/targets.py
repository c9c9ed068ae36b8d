"""Depth targets of one stereo frame at the original resolution: the annotated maps, or LiDAR
maps (projected here or read) for ``raw``, ``filtered`` (the occlusion filter's points removed)
and ``audited`` (the audit's ``farther`` pixels removed, from its flags or classed here).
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
    """Where one drive's LiDAR targets come from: the opened drive (``inputs``) or ``projected`` maps,
    and the audit's ``flags``; ``spec`` with deskew resolved for the drive."""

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
    """``{cam: (H0, W0) float32 depth}`` (0 = none) of cams 2 and 3, each of ``size`` ``(width, height)``."""
    return {cam: read_depth_png(path, size) for cam, path in zip(COLOR_CAMS, paths)}


def lidar_targets(
    lidar: LidarInputs, frame: int, size: tuple[int, int], annotated: tuple[Path, Path] | None = None
) -> tuple[dict[int, np.ndarray], dict]:
    """``({cam: (H0, W0) float32 depth}, details)`` of one frame; ``annotated``: the maps the audited
    source without flags classes against. ``details`` go into the sample's provenance."""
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
