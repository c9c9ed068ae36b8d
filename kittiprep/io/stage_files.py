"""Reading and writing the files one stage leaves for the next, in KITTI's depth layout.

- projected maps ``<drive>/proj_depth/velodyne_raw/image_0X/%010d.{png,npz}`` (ours or
  KITTI's ``data_depth_velodyne``);
- occlusion flags ``<drive>/proj_depth/occlusion_flags/image_0X/%010d.png`` (uint8 codes);
- the ``meta.json`` beside them: the settings that made them.

Paths come from :mod:`kittiprep.io.layout`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from kitbase.atomic import write_bytes_atomic
from kitbase.errors import KittiFormatError
from kittiprep.io.images import read_depth_npz, read_depth_png, read_gray, write_gray
from kittiprep.io.layout import DepthMaps, depth_maps, find_depth_maps
from kittiprep.io.text import read_text

# The formats of a projected map, in the order a reader looks for them: ``png`` (uint16,
# depth * 256, KITTI's) and ``npz`` (float32).
MAP_FORMATS = ("png", "npz")


def read_meta(maps: DepthMaps) -> dict:
    """The folder's ``meta.json`` (empty when there is none, as in KITTI's own releases).

    Raises:
        KittiFormatError: a ``meta.json`` that is not a JSON object.
    """
    if not maps.meta.is_file():
        return {}
    try:
        meta = json.loads(read_text(maps.meta))
    except json.JSONDecodeError as exc:
        raise KittiFormatError(maps.meta, f"not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise KittiFormatError(maps.meta, "expected a JSON object")
    return meta


def write_meta(maps: DepthMaps, meta: dict) -> None:
    """Write ``meta.json`` atomically (the folder must exist)."""
    write_bytes_atomic(maps.meta, (json.dumps(meta, indent=2) + "\n").encode())


def locate(roots: Path | Sequence[Path], drive_name: str, kind: str, what: str) -> DepthMaps:
    """The drive's maps of ``kind`` under the first of ``roots`` that has them (directly, or
    under ``train/`` or ``val/``).

    Raises:
        KittiFormatError: no root has them.
    """
    roots = [Path(roots)] if isinstance(roots, (str, Path)) else [Path(r) for r in roots]
    for root in roots:
        maps = find_depth_maps(root, drive_name, kind)
        if maps is not None:
            return maps
    where = depth_maps(roots[0], drive_name, kind).folder
    also = f" or under {len(roots) - 1} more roots" if len(roots) > 1 else ""
    raise KittiFormatError(where, f"{what} of drive {drive_name} are missing (also looked under train/ and val/{also})")


def projected_map_path(maps: DepthMaps, cam: int, frame: int) -> Path | None:
    """The PNG or ``.npz`` map of ``frame``, or None."""
    for ext in MAP_FORMATS:
        path = maps.path(cam, frame, ext)
        if path.is_file():
            return path
    return None


def read_projected(maps: DepthMaps, cam: int, frame: int, size: tuple[int, int]) -> np.ndarray:
    """An existing projected map, PNG (KITTI encoding) or ``.npz`` (float32).

    Raises:
        KittiFormatError: missing, unreadable or of another size than ``size`` (w, h).
    """
    path = projected_map_path(maps, cam, frame)
    if path is None:
        raise KittiFormatError(maps.path(cam, frame), f"projected map of camera {cam}, frame {frame} is missing")
    return read_depth_png(path, size) if path.suffix == ".png" else read_depth_npz(path, size)


def write_flags(maps: DepthMaps, cam: int, frame: int, classes: np.ndarray) -> None:
    """One frame's (H, W) uint8 class map as a PNG, atomically (the folders are created)."""
    path = maps.path(cam, frame)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_gray(path, classes)


def read_flags(maps: DepthMaps, cam: int, frame: int, size: tuple[int, int]) -> np.ndarray:
    """One frame's (H, W) uint8 class map.

    Raises:
        KittiFormatError: missing, unreadable, not uint8 or of another size.
    """
    return read_gray(maps.path(cam, frame), size)
