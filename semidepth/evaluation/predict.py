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
    """Refuse an input that is not an 8-bit colour image (a uint16 depth PNG, a grey picture),
    or, with ``kb_crop``, one smaller than the KB window.

    Raises:
        KittiFormatError: names the file and what it is.
    """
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
    """Write ``<stem>_depth.png`` (uint16, depth * 256, KITTI encoding) and ``<stem>_color.png``.

    Args:
        max_depth: the depth cap in metres (default: the model file's depth range,
            :attr:`InferenceModel.depth_range`).
        kb_crop: the network sees each image's KB window; the maps hold 0 (no estimate) outside.
        colormap: also ``<stem>_colormap.png``: the depth on one fixed scale with a colour bar
            (:func:`semidepth.evaluation.pictures.depth_picture`).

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
        _, rho = predict_both(net, rgb, kb_crop)
        depth = depth_or_none(rho, min_depth, max_depth)
        write_depth_png(depth_path, depth)
        write_rgb(color_path, colorize_inverse_depth(rho))
        if colormap:
            write_rgb(out / f"{image.stem}_colormap.png", depth_picture(depth, max_depth))
        written.append((depth_path, color_path))
    return written


def write_submission(net: InferenceModel, images: list[Path], folder: Path, kb_crop: bool = False) -> Path:
    """Predict every image and write ``folder/<image name>`` (uint16, depth x 256, the image's size)
    and :func:`zip_path` holding them at its root; the folder must be new or empty. Returns the zip.

    Both are built under temporary names and checked (:func:`check_submission`) before they take
    their names: a failure leaves neither.

    ``kb_crop``: the network sees each image's KB window; the map holds 0 (no estimate) outside it.

    Raises:
        ValueError: two images share a file name, or the folder holds files.
        KittiFormatError: an image that is not a readable PNG, or a map that breaks a rule.
    """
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
