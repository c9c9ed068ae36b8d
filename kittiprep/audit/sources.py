"""The annotated maps the audit compares against."""

from __future__ import annotations

from pathlib import Path

from kitbase.errors import KittiFormatError
from kittiprep.io.layout import DEPTH_SUBSETS, GROUNDTRUTH, DepthMaps, DrivePaths, find_depth_maps


def annotated_folder(root: Path, drive_name: str) -> DepthMaps:
    """``root/{train,val}/<drive>/proj_depth/groundtruth``, whichever exists."""
    maps = find_depth_maps(root, drive_name, GROUNDTRUTH, DEPTH_SUBSETS)
    if maps is None:
        raise KittiFormatError(root / "{train,val}" / drive_name, "the drive's annotated folder is missing")
    return maps


def annotated_frames(maps: DepthMaps, cam: int, drive: DrivePaths, drive_frames: set[int]) -> list[int]:
    """Frame numbers with an annotated map for ``cam``; a number the drive does not know
    (``drive_frames``: every frame with a scan or an image) is an error."""
    cam_dir = maps.cam_dir(cam)
    if not cam_dir.is_dir():
        raise KittiFormatError(cam_dir, f"annotated maps of camera {cam} are missing")
    frames = []
    for path in sorted(cam_dir.glob("*.png")):
        if not path.stem.isdigit():
            raise KittiFormatError(path, "unexpected file name (expected %010d.png)")
        frame = int(path.stem)
        if frame not in drive_frames:
            raise KittiFormatError(path, f"frame {frame} does not exist in the drive {drive.root}")
        frames.append(frame)
    return frames
