"""``semidepth predict``: depth maps for images of any size, as pictures or as a KITTI submission
(its layout and checks: :mod:`semidepth.evaluation.files`)."""

from __future__ import annotations

import zipfile
from pathlib import Path

import cv2
import numpy as np

from kitbase.atomic import atomic_path
from kitbase.errors import KittiFormatError
from kitbase.protocol import check_kb_size
from kittiprep.io.images import colour_image_header, read_rgb, write_depth_png, write_rgb
from semidepth.evaluation.files import check_submission, check_submission_inputs, zip_path
from semidepth.evaluation.inference import InferenceModel, depth_or_none, predict_both
from semidepth.evaluation.pictures import depth_picture


def colorize_inverse_depth(rho: np.ndarray) -> np.ndarray:
    """(H, W) inverse depth -> (H, W, 3) uint8 RGB (magma, normalised by the 95th percentile)."""
    scale = max(float(np.percentile(rho, 95)), 1e-6)
    v = np.clip(rho / scale, 0, 1)
    bgr = cv2.applyColorMap((v * 255).astype(np.uint8), cv2.COLORMAP_MAGMA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def check_colour_image(path: Path, kb_crop: bool = False) -> None:
    """Refuse (KittiFormatError) an input that is not an 8-bit colour image, or, with ``kb_crop``,
    one smaller than the KB window."""
    header = colour_image_header(path)
    if header is not None and not header[2]:
        raise KittiFormatError(
            path,
            "not an 8-bit colour image (a 16-bit or one-channel PNG, such as a KITTI depth map?); "
            "predict takes the camera's colour images",
        )
    if header is not None and kb_crop:
        check_kb_size(path, header[1], header[0])


def output_paths(images: list[Path], out: Path) -> list[tuple[Path, Path]]:
    """``(out/<stem>_depth.png, out/<stem>_color.png)`` per image (KITTI's naming); two inputs of
    one stem are refused (ValueError naming both) before anything is written."""
    seen: dict[str, Path] = {}
    for image in images:
        other = seen.setdefault(image.stem, image)
        if other != image and other.resolve() != image.resolve():
            raise ValueError(
                f"{other} and {image} would both write {out / (image.stem + '_depth.png')}; "
                "predict them into separate --out folders (or rename one)"
            )
    return [(out / f"{image.stem}_depth.png", out / f"{image.stem}_color.png") for image in images]


def predict_images(
    net: InferenceModel,
    images: list[Path],
    out: Path,
    max_depth: float | None = None,
    kb_crop: bool = False,
    colormap: bool = False,
) -> list[tuple[Path, Path]]:
    """Write and return ``<stem>_depth.png`` (uint16, depth x 256) and ``<stem>_color.png`` per
    image, depth capped at ``max_depth`` (default: the model file's). ``kb_crop``: the network
    sees the KB window, 0 (no estimate) outside; ``colormap``: also ``<stem>_colormap.png``
    (:func:`~semidepth.evaluation.pictures.depth_picture`)."""
    if not out.is_dir():
        raise FileNotFoundError(f"{out}: output folder does not exist")
    min_depth, cap = net.depth_range
    max_depth = cap if max_depth is None else max_depth
    written = []
    for image, (depth_path, color_path) in zip(images, output_paths(images, out)):
        if (depth_path, color_path) in written:  # the same file given twice
            continue
        _, rho = predict_both(net, read_rgb(image), kb_crop)
        depth = depth_or_none(rho, min_depth, max_depth)
        write_depth_png(depth_path, depth)
        write_rgb(color_path, colorize_inverse_depth(rho))
        if colormap:
            write_rgb(out / f"{image.stem}_colormap.png", depth_picture(depth, max_depth))
        written.append((depth_path, color_path))
    return written


def write_submission(net: InferenceModel, images: list[Path], folder: Path, kb_crop: bool = False) -> Path:
    """Write ``folder/<image name>`` (uint16, depth x 256) per image and return :func:`zip_path`
    holding them; both are built under temporary names and checked first, so a failure leaves
    neither (errors: :func:`check_submission_inputs`, :func:`check_submission`)."""
    check_submission_inputs(images, folder, kb_crop)
    min_depth, max_depth = net.depth_range
    folder.parent.mkdir(parents=True, exist_ok=True)
    out = zip_path(folder)
    with atomic_path(folder) as built:
        built.mkdir()
        for image in images:
            _, rho = predict_both(net, read_rgb(image), kb_crop)
            write_depth_png(built / image.name, depth_or_none(rho, min_depth, max_depth))
        with atomic_path(out) as zipped:
            with zipfile.ZipFile(zipped, "w", zipfile.ZIP_DEFLATED) as z:
                for name in sorted(p.name for p in images):
                    z.write(built / name, arcname=name)
            check_submission(built, images, (min_depth, max_depth), zipped)
    return out
