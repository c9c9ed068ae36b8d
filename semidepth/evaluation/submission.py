"""A KITTI depth-prediction submission: the folder (and zip) the benchmark's server takes.

The devkit's readme states the rules: results in the ground truth's data format, a uint16 PNG
per test image (one channel, 16 bit; depth in metres = value / 256, 0 = no estimate), named as
the image (``0000000000.png`` to ``0000000499.png`` for the 500 test images), at the image's
size (the test images are 1216 x 352), all in the zip's root folder. :func:`check_submission`
checks a folder and its zip against those rules: the files named as the given images and
nothing else, their format and size, their depths within the depth range written (what
depth x 256 gives; a map of another scale falls outside), the zip's root; a count or names
other than the test set's (:data:`kittiprep.io.selection.TEST_IMAGES` images,
:func:`kittiprep.io.selection.anonymous_name`) is a warning (:func:`submission_warnings`):
a mirror of a few frames legitimately holds fewer.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import cv2
import numpy as np

from kitbase.atomic import atomic_path
from kitbase.errors import KittiFormatError
from kitbase.protocol import check_kb_size
from kittiprep.io.images import is_complete_depth_png, png_header, read_rgb, write_depth_png
from kittiprep.io.selection import TEST_IMAGES, anonymous_name
from semidepth.evaluation.inference import InferenceModel, depth_or_none, predict_both

DEPTH_SCALE = 256  # KITTI's uint16 depth PNGs: value = depth (m) x 256


def zip_path(folder: Path) -> Path:
    """The zip beside a submission folder: ``<folder>.zip``."""
    return folder.with_name(folder.name + ".zip")


def check_submission_inputs(images: list[Path], folder: Path, kb_crop: bool = False) -> None:
    """Refuse, before anything runs, inputs a submission cannot be made of: an image that is not
    a readable ``.png`` (the server's names are the images' own), one smaller than the KB window
    with ``kb_crop``, two images of one name, or a ``folder`` that holds files.

    Raises:
        KittiFormatError: an image that is not a ``.png``, whose PNG header cannot be read, or
            (``kb_crop``) smaller than the window.
        ValueError: two images share a file name, or the folder is not empty.
    """
    names = [p.name for p in images]
    if len(set(names)) != len(names):
        raise ValueError(
            f"two input images share a file name (e.g. {next(n for n in names if names.count(n) > 1)}): "
            "a submission names each prediction after its image"
        )
    for image in images:
        if image.suffix.lower() != ".png":
            raise KittiFormatError(image, "expected a .png test image (the server's names are the images' own)")
        header = png_header(image)
        if header is None:
            raise KittiFormatError(image, "expected a whole PNG image (its header could not be read)")
        if kb_crop:
            check_kb_size(image, header[1], header[0])
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise ValueError(f"{folder}: not empty; a submission folder holds its predictions alone")


def submission_warnings(images: list[Path]) -> list[str]:
    """Warning lines where ``images`` are not the test set's: not :data:`TEST_IMAGES` of them,
    or not named ``0000000000.png`` on (the server scores the whole set, under those names)."""
    names = sorted(p.name for p in images)
    warnings = []
    if len(names) != TEST_IMAGES:
        warnings.append(
            f"warning: {len(names)} predictions; the benchmark's test set has {TEST_IMAGES} images "
            "(the server takes them all)"
        )
    expected = [anonymous_name(i) for i in range(len(names))]
    if names != expected:
        wrong = next(n for n, e in zip(names, expected) if n != e)
        warnings.append(
            f"warning: the test images are named {expected[0]} on, in order; {wrong} is not "
            "(the predictions are named as the images given)"
        )
    return warnings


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


def check_submission(
    folder: Path, images: list[Path], depth_range: tuple[float, float] | None = None, zipped: Path | None = None
) -> None:
    """Refuse a submission that breaks the devkit's rules: one PNG per image of the same name and
    nothing else, each one channel of 16 bits at its image's size, its estimates (non-zero
    values) within ``depth_range`` x 256 where one is given (a map of metres, or of another
    scale, falls outside), and the zip (``zipped``, default :func:`zip_path`) holding exactly
    those files at its root. The test set's count and names are :func:`submission_warnings`'.

    Raises:
        KittiFormatError: the first broken rule, naming the file.
    """
    want = sorted(p.name for p in images)
    have = sorted(p.name for p in folder.iterdir())
    if have != want:
        extra, lacking = sorted(set(have) - set(want)), sorted(set(want) - set(have))
        raise KittiFormatError(
            folder,
            f"expected {len(want)} files named as the images, got {len(have)}"
            + (f"; extra {extra[:3]}" if extra else "")
            + (f"; missing {lacking[:3]}" if lacking else ""),
        )
    for image in images:
        path, size = folder / image.name, png_header(image)
        if size is None:
            raise KittiFormatError(image, "expected a whole PNG image (its header could not be read)")
        if not is_complete_depth_png(path, size[:2]):
            header = png_header(path)
            got = (
                "an unreadable PNG"
                if header is None
                else f"{header[0]}x{header[1]}, {header[2]}-bit, colour type {header[3]}"
            )
            raise KittiFormatError(
                path, f"expected a one-channel 16-bit PNG of its image's size {size[0]}x{size[1]}, got {got}"
            )
        if depth_range is not None:
            _check_scale(path, depth_range)
    zipped = zip_path(folder) if zipped is None else zipped
    with zipfile.ZipFile(zipped) as z:
        if sorted(z.namelist()) != want:
            raise KittiFormatError(zipped, "expected the predictions alone, at the zip's root")


def _check_scale(path: Path, depth_range: tuple[float, float]) -> None:
    """Refuse a map whose estimates (non-zero values) lie outside ``depth_range`` x 256."""
    values = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    estimates = values[values > 0]
    low, high = int(np.floor(depth_range[0] * DEPTH_SCALE)), int(np.ceil(depth_range[1] * DEPTH_SCALE))
    if estimates.size and (estimates.min() < low or estimates.max() > high):
        raise KittiFormatError(
            path,
            f"values {int(estimates.min())}..{int(estimates.max())}, expected depth x "
            f"{DEPTH_SCALE} within {depth_range[0]:g}-{depth_range[1]:g} m ({low}..{high}) "
            "or 0 (no estimate)",
        )
