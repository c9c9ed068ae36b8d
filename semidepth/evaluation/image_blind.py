"""The image-blind baseline: the depth a network that ignored its input could learn at best.

At each pixel of the full-size image, the median of the training frames' projected LiDAR
depth at that pixel; where no training frame had a point there, the median of all the
training points in the pixel's row; in rows no point ever reached (above the LiDAR's
field of view), the median of the nearest row that has points. Scored like the network
(same truth, crop, range and clamp), it tells a user at once whether the network learned
from the image: a network that does not beat it clearly has learned the scene's average
layout, not depth.

The per-pixel median needs every frame's map at once, so at most ``max_frames`` frames
(evenly spaced over the training frames, in their order) enter it; 200 maps of KITTI's
1242 x 375 take 370 MB as float32.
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
    """The baseline's depth map from the training frames' sparse depth maps.

    Args:
        maps: N >= 1 maps (H, W), metres, 0 = no point; all the same size.

    Returns:
        (H, W) float32 depth, positive wherever some row of the training maps had a point.

    Raises:
        ValueError: no maps, maps of different sizes, or no point in any map.
    """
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
    row = row[nearest]
    out = np.where(np.isfinite(pixel), pixel, row[:, None])
    return out.astype(np.float32)


def baseline_from_files(
    paths: Sequence[Path], size: tuple[int, int] | None = None, max_frames: int = MAX_FRAMES
) -> tuple[np.ndarray, int]:
    """The baseline from the training frames' projected depth PNGs (``kittiprep project``'s maps).

    At most ``max_frames`` of ``paths`` (:func:`spaced`) enter it. Maps of another size than
    ``size`` (KITTI's days differ by a few pixels) are brought to it by the cache's z-buffer
    rule (:func:`kitbase.resize.resize_sparse_nearest`: each point lands once, at the same
    place relative to the image's size). That is how the cache shows every frame to the
    network, so the baseline is the best a network blind to the image could learn from them.

    Args:
        size: ``(H, W)`` of the baseline; default: the first map's.

    Returns:
        ``((H, W) float32 depth, number of maps used)``.

    Raises:
        ValueError: no paths.
    """
    from kitbase.resize import resize_sparse_nearest
    from kittiprep.io.images import read_depth_png

    if not paths:
        raise ValueError("image-blind baseline: no projected map of a training frame")
    maps = [read_depth_png(p) for p in spaced(list(paths), max_frames)]
    height, width = size or maps[0].shape
    same = [m if m.shape == (height, width) else resize_sparse_nearest(m, height, width) for m in maps]
    return image_blind_depth(same), len(maps)


def baseline_at(baseline: np.ndarray, height: int, width: int) -> np.ndarray:
    """The baseline for an image of another size (KITTI's days differ by a few pixels): nearest resize."""
    if baseline.shape == (height, width):
        return baseline
    return cv2.resize(baseline, (width, height), interpolation=cv2.INTER_NEAREST)
