"""``semidepth predict``: depth maps for images of any size."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from kittiprep.io.images import read_rgb, write_depth_png, write_rgb
from semidepth.evaluation.inference import InferenceModel, depth_from_inverse, predict_with


def colorize_inverse_depth(rho: np.ndarray) -> np.ndarray:
    """(H, W) inverse depth -> (H, W, 3) uint8 RGB (magma, normalised by the 95th percentile)."""
    scale = max(float(np.percentile(rho, 95)), 1e-6)
    v = np.clip(rho / scale, 0, 1)
    bgr = cv2.applyColorMap((v * 255).astype(np.uint8), cv2.COLORMAP_MAGMA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def output_paths(images: list[Path], out: Path) -> list[tuple[Path, Path]]:
    """``(out/<stem>_depth.png, out/<stem>_color.png)`` per image.

    Names stay ``<stem>_depth.png`` (what scripts that follow KITTI's naming expect), so two
    inputs with one stem (``a/x.png b/x.jpg``) would write the same files: that is refused,
    before anything is written, rather than one silently overwriting the other.

    Raises:
        ValueError: two different inputs share a stem (names both).
    """
    seen: dict[str, Path] = {}
    for image in images:
        other = seen.setdefault(image.stem, image)
        if other != image and other.resolve() != image.resolve():
            raise ValueError(f"{other} and {image} would both write {out / (image.stem + '_depth.png')}; "
                             "predict them into separate --out folders (or rename one)")
    return [(out / f"{image.stem}_depth.png", out / f"{image.stem}_color.png") for image in images]


def predict_images(net: InferenceModel, images: list[Path], out: Path, max_depth: float | None = None) -> list[tuple[Path, Path]]:
    """Write ``<stem>_depth.png`` (uint16, depth * 256, KITTI encoding) and ``<stem>_color.png``.

    Args:
        max_depth: the depth cap in metres (default: the model file's depth range,
            :attr:`InferenceModel.depth_range`).

    Returns:
        The written (depth, picture) paths per image.

    Raises:
        ValueError: two inputs share a stem (see :func:`output_paths`).
    """
    if not out.is_dir():
        raise FileNotFoundError(f"{out}: output folder does not exist")
    min_depth, cap = net.depth_range
    max_depth = cap if max_depth is None else max_depth
    written = []
    for image, (depth_path, color_path) in zip(images, output_paths(images, out)):
        if (depth_path, color_path) in written:  # the same file given twice
            continue
        rgb = read_rgb(image)
        rho = predict_with(net, rgb)
        write_depth_png(depth_path, depth_from_inverse(rho, min_depth, max_depth))
        write_rgb(color_path, colorize_inverse_depth(rho))
        written.append((depth_path, color_path))
    return written
