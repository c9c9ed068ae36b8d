"""The z-buffer: for each pixel, the nearest of the points that fall on it."""

from __future__ import annotations

import numpy as np


def rasterize_nearest(
    flat: np.ndarray, z: np.ndarray, n_pixels: int, with_winner: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """(M,) flat pixel indices and positive depths -> ``(depth, winner)``: (n_pixels,) float32 nearest
    depth (0 = empty) and int64 index of the kept point (-1 = empty; None without ``with_winner``)."""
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
