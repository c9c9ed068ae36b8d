"""Depth drawn for people: colour panels, labels, and a depth picture with a colour bar on one
fixed scale (``semidepth predict --colormap``; the pipelines' panels too)."""

from __future__ import annotations

import cv2
import numpy as np

GREY = 153  # panels' "no truth here"
# The fixed scale of --colormap pictures: inverse depth from 1 / max depth (dark) to 1 / 2 m (bright).
NEAREST_SHOWN_M = 2.0
BAR_TICKS_M = (2.0, 5.0, 10.0, 20.0, 80.0)
BAR_WIDTH = 110  # pixels: the strip and its labels


def inverse(depth: np.ndarray) -> np.ndarray:
    """1 / depth where depth > 0, else 0."""
    return np.where(depth > 0, 1.0 / np.maximum(depth, 1e-6), 0.0)


def coloured(values: np.ndarray, cmap: str, top: float, where: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB: ``values`` / ``top`` through a matplotlib colour map where ``where``, grey elsewhere."""
    from matplotlib import colormaps

    rgb = (colormaps[cmap](np.clip(values / top, 0.0, 1.0))[..., :3] * 255).astype(np.uint8)
    return np.where(where[..., None], rgb, np.uint8(GREY))


def label(panel: np.ndarray, text: str) -> np.ndarray:
    """``panel`` with ``text`` written in its top-left corner (white on a black box)."""
    out = np.ascontiguousarray(panel).copy()
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.6, 1)
    cv2.rectangle(out, (0, 0), (w + 12, h + base + 10), (0, 0, 0), -1)
    cv2.putText(out, text, (6, h + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def depth_picture(depth: np.ndarray, max_depth: float) -> np.ndarray:
    """(H, W + :data:`BAR_WIDTH`, 3) uint8 RGB: (H, W) ``depth`` (m, 0 = none: grey) as inverse
    depth through magma from ``1 / max_depth`` to ``1 / NEAREST_SHOWN_M``, with a colour bar in metres."""
    if depth.ndim != 2:
        raise ValueError(f"depth: expected (H, W), got {depth.shape}")
    if not max_depth > NEAREST_SHOWN_M:
        raise ValueError(f"max depth: expected more than {NEAREST_SHOWN_M:g} m, got {max_depth:g}")
    low, high = 1.0 / max_depth, 1.0 / NEAREST_SHOWN_M
    height = depth.shape[0]
    panel = coloured(inverse(depth) - low, "magma", high - low, depth > 0)
    rows = np.linspace(high, low, height)[:, None]  # near at the top
    bar = np.full((height, BAR_WIDTH, 3), 255, np.uint8)
    bar[:, 8:30] = coloured(np.repeat(rows, 22, axis=1) - low, "magma", high - low, np.ones((height, 22), bool))
    for tick in (t for t in BAR_TICKS_M if NEAREST_SHOWN_M <= t <= max_depth):
        y = int(round((high - 1.0 / tick) / (high - low) * (height - 1)))
        cv2.line(bar, (30, y), (38, y), (0, 0, 0), 1)
        at = (42, min(max(y + 5, 12), height - 3))
        cv2.putText(bar, f"{tick:g} m", at, cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([panel, bar], axis=1)
