"""The files one stage leaves for the next: projected maps (``.png`` or ``.npz``), occlusion flags
(uint8 PNGs) and the ``meta.json`` beside them (the settings that made them)."""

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

# The formats of a projected map, in the order a reader looks for them.
MAP_FORMATS = ("png", "npz")


def read_meta(maps: DepthMaps) -> dict:
    """The folder's ``meta.json`` ({} where there is none, as in KITTI's releases)."""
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
    write_bytes_atomic(maps.meta, (json.dumps(meta, indent=2) + "\n").encode())


def locate(roots: Path | Sequence[Path], drive_name: str, kind: str, what: str) -> DepthMaps:
    """The drive's maps of ``kind`` under the first of ``roots`` that has them (KittiFormatError: none)."""
    roots = [Path(roots)] if isinstance(roots, (str, Path)) else [Path(r) for r in roots]
    for root in roots:
        maps = find_depth_maps(root, drive_name, kind)
        if maps is not None:
            return maps
    where = depth_maps(roots[0], drive_name, kind).folder
    also = f" or under {len(roots) - 1} more roots" if len(roots) > 1 else ""
    raise KittiFormatError(where, f"{what} of drive {drive_name} are missing (also looked under train/ and val/{also})")


def projected_map_path(maps: DepthMaps, cam: int, frame: int) -> Path | None:
    paths = (maps.path(cam, frame, ext) for ext in MAP_FORMATS)
    return next((path for path in paths if path.is_file()), None)


def read_projected(maps: DepthMaps, cam: int, frame: int, size: tuple[int, int]) -> np.ndarray:
    """An existing projected map (KittiFormatError: missing, unreadable, not of ``size`` (w, h))."""
    path = projected_map_path(maps, cam, frame)
    if path is None:
        raise KittiFormatError(maps.path(cam, frame), f"projected map of camera {cam}, frame {frame} is missing")
    return read_depth_png(path, size) if path.suffix == ".png" else read_depth_npz(path, size)


def write_flags(maps: DepthMaps, cam: int, frame: int, classes: np.ndarray) -> None:
    """One frame's (H, W) uint8 class map as a PNG, atomically (folders created)."""
    path = maps.path(cam, frame)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_gray(path, classes)


def read_flags(maps: DepthMaps, cam: int, frame: int, size: tuple[int, int]) -> np.ndarray:
    return read_gray(maps.path(cam, frame), size)
