"""The z-buffer: for each pixel, the nearest of the points that fall on it.

One sort of ``(pixel, depth)`` keys; the LiDAR projection and the sparse-map resize
both keep the nearest surface per pixel with it.
"""

from __future__ import annotations

import numpy as np


def rasterize_nearest(
    flat: np.ndarray, z: np.ndarray, n_pixels: int, with_winner: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Z-buffer: for each pixel the nearest of the points that fall on it.

    Args:
        flat: (M,) int flat pixel index of each point (all inside the image).
        z: (M,) positive depths.
        n_pixels: height * width.
        with_winner: also return the index of the point kept at each pixel.

    Returns:
        ``(depth, winner)``: (n_pixels,) float32 depth (0 = empty) and (n_pixels,)
        int64 index into ``flat``/``z`` of the point kept (-1 = empty), or None.
    """
    # One sort of (pixel, depth) packed in an int64 key: positive float32 depths
    # order like their bit patterns, so the first entry of a pixel group is the nearest.
    z32 = np.asarray(z, dtype=np.float32)
    key = (np.asarray(flat, dtype=np.int64) << 32) | z32.view(np.uint32).astype(np.int64)
    depth = np.zeros(n_pixels, dtype=np.float32)
    if not with_winner:  # fast path: sort the keys themselves, no gathers
        key.sort()
        pix = key >> 32
        first = np.ones(pix.size, dtype=bool)
        first[1:] = pix[1:] != pix[:-1]
        depth[pix[first]] = (key[first] & 0xFFFFFFFF).astype(np.uint32).view(np.float32)
        return depth, None
    order = np.argsort(key, kind="stable")
    pix = np.asarray(flat)[order]
    first = np.ones(pix.size, dtype=bool)
    first[1:] = pix[1:] != pix[:-1]
    chosen = order[first]
    depth[pix[first]] = z32[chosen]
    winner = np.full(n_pixels, -1, dtype=np.int64)
    winner[pix[first]] = chosen
    return depth, winner
