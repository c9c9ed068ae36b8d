"""Finding and reading the maps the audit compares."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from kittiprep.errors import KittiFormatError
from kittiprep.io.images import read_depth_npz, read_depth_png
from kittiprep.io.layout import DrivePaths

META_NAME = "meta.json"


def annotated_folder(root: Path, drive_name: str) -> Path:
    """``root/{train,val}/<drive>/proj_depth/groundtruth``, whichever exists."""
    for split in ("train", "val"):
        folder = root / split / drive_name / "proj_depth" / "groundtruth"
        if folder.is_dir():
            return folder
    raise KittiFormatError(root / "{train,val}" / drive_name, "the drive's annotated folder is missing")


def annotated_frames(folder: Path, cam: int, drive: DrivePaths, drive_frames: set[int]) -> list[int]:
    """Frame ids with an annotated map for ``cam``; an id the drive lacks is an error."""
    cam_dir = folder / f"image_0{cam}"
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


def projected_meta(root: Path, drive_name: str) -> dict:
    """The ``meta.json`` ``kittiprep project`` wrote beside its maps (empty if absent)."""
    path = root / drive_name / "proj_depth" / "velodyne_raw" / META_NAME
    return json.loads(path.read_text()) if path.is_file() else {}


def read_projected(root: Path, drive_name: str, cam: int, frame: int, size: tuple[int, int]) -> np.ndarray:
    """An existing projected map, PNG or npz."""
    folder = root / drive_name / "proj_depth" / "velodyne_raw" / f"image_0{cam}"
    png, npz = folder / f"{frame:010d}.png", folder / f"{frame:010d}.npz"
    if png.is_file():
        return read_depth_png(png, size)
    if npz.is_file():
        return read_depth_npz(npz, size)
    raise KittiFormatError(png, f"projected map of frame {frame} is missing (frame ids of --projected and the annotated maps do not match)")
