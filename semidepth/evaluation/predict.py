"""``semidepth predict``: depth maps for images of any size."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from kittiprep.io.images import read_rgb, write_depth_png, write_rgb
from semidepth.evaluation.inference import InferenceModel, depth_from_inverse, predict_inverse_depth


def colorize_inverse_depth(rho: np.ndarray) -> np.ndarray:
    """(H, W) inverse depth -> (H, W, 3) uint8 RGB (magma, normalised by the 95th percentile)."""
    scale = max(float(np.percentile(rho, 95)), 1e-6)
    v = np.clip(rho / scale, 0, 1)
    bgr = cv2.applyColorMap((v * 255).astype(np.uint8), cv2.COLORMAP_MAGMA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def predict_images(net: InferenceModel, images: list[Path], out: Path, max_depth: float = 80.0) -> list[tuple[Path, Path]]:
    """Write ``<stem>_depth.png`` (uint16, depth * 256, KITTI encoding) and ``<stem>_color.png``.

    Returns:
        The written (depth, picture) paths per image.
    """
    if not out.is_dir():
        raise FileNotFoundError(f"{out}: output folder does not exist")
    written = []
    for image in images:
        rgb = read_rgb(image)
        rho = predict_inverse_depth(net.model, rgb, net.height, net.width, net.device)
        depth_path, color_path = out / f"{image.stem}_depth.png", out / f"{image.stem}_color.png"
        write_depth_png(depth_path, depth_from_inverse(rho, 1e-3, max_depth))
        write_rgb(color_path, colorize_inverse_depth(rho))
        written.append((depth_path, color_path))
    return written
