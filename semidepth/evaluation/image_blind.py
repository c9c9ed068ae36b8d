"""The image-blind baseline: the best depth a network that ignored its input could learn.

Per pixel the median of the training frames' LiDAR depth there; without points, the median of
its row; in rows no point reached, the nearest row's. A network that does not clearly beat it
learned the scene's average layout, not depth. At most ``max_frames`` frames enter it (evenly
spaced; 200 KITTI maps take 370 MB).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

MAX_FRAMES = 200


def spaced(items: Sequence, max_items: int = MAX_FRAMES) -> list:
    """At most ``max_items`` of ``items``, evenly spaced, first included, order kept."""
    if max_items < 1:
        raise ValueError(f"max_items: expected >= 1, got {max_items}")
    if len(items) <= max_items:
        return list(items)
    picks = np.linspace(0, len(items) - 1, max_items).round().astype(int)
    return [items[i] for i in picks]


def image_blind_depth(maps: Sequence[np.ndarray]) -> np.ndarray:
    """(H, W) float32 baseline of N >= 1 sparse (H, W) maps (m, 0 = none); ValueError for no maps,
    maps of several sizes, or no point."""
    if len(maps) == 0:
        raise ValueError("image_blind_depth: expected at least one training map, got none")
    shapes = {np.shape(m) for m in maps}
    if len(shapes) != 1 or len(next(iter(shapes))) != 2:
        raise ValueError(f"image_blind_depth: expected (H, W) maps of one size, got {sorted(shapes)}")
    stack = np.stack([np.asarray(m, dtype=np.float32) for m in maps])
    valid = stack > 0
    if not valid.any():
        raise ValueError("image_blind_depth: the training maps hold no LiDAR point")
    stack[~valid] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN pixels and rows are filled below
        pixel = np.nanmedian(stack, axis=0)
        row = np.nanmedian(stack.transpose(1, 0, 2).reshape(stack.shape[1], -1), axis=1)
    covered = np.nonzero(np.isfinite(row))[0]
    nearest = covered[np.abs(np.arange(row.size)[:, None] - covered[None, :]).argmin(axis=1)]
    return np.where(np.isfinite(pixel), pixel, row[nearest][:, None]).astype(np.float32)


def baseline_from_files(
    paths: Sequence[Path], size: tuple[int, int] | None = None, max_frames: int = MAX_FRAMES
) -> tuple[np.ndarray, int]:
    """``(baseline, maps used)`` of projected depth PNGs at ``size`` (default: the first map's);
    other sizes are brought to it as the cache brings them (z-buffer). ValueError: no paths."""
    from kitbase.resize import resize_sparse_nearest
    from kittiprep.io.images import read_depth_png

    if not paths:
        raise ValueError("image-blind baseline: no projected map of a training frame")
    maps = [read_depth_png(p) for p in spaced(list(paths), max_frames)]
    height, width = size or maps[0].shape
    same = [m if m.shape == (height, width) else resize_sparse_nearest(m, height, width) for m in maps]
    return image_blind_depth(same), len(maps)


def baseline_at(baseline: np.ndarray, height: int, width: int) -> np.ndarray:
    """The baseline at another image size (nearest)."""
    if baseline.shape == (height, width):
        return baseline
    return cv2.resize(baseline, (width, height), interpolation=cv2.INTER_NEAREST)
