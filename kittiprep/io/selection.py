"""KITTI's depth-selection layouts (``data_depth_selection``): ``val_selection_cropped/`` (1,000
KB-window crops of validation frames, four folders of ``<drive>_<kind>_<frame:010d>_image_0<cam>``
files) and ``test_depth_prediction_anonymous/`` (500 images ``<index:010d>.png``). An intrinsics
file holds the cropped image's 3 x 3 K, row-major, on one line.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kitbase.atomic import write_text_atomic
from kitbase.errors import KittiFormatError, check_choice
from kittiprep.io.layout import DRIVE_PATTERN

VAL_SELECTION = "val_selection_cropped"
TEST_PREDICTION = "test_depth_prediction_anonymous"
IMAGE, VELODYNE_RAW, GROUNDTRUTH_DEPTH, INTRINSICS = "image", "velodyne_raw", "groundtruth_depth", "intrinsics"
VAL_FOLDERS = (IMAGE, VELODYNE_RAW, GROUNDTRUTH_DEPTH, INTRINSICS)
TEST_FOLDERS = (IMAGE, INTRINSICS)
TEST_IMAGES = 500  # the benchmark's test images

_VAL_NAME = re.compile(
    rf"^{DRIVE_PATTERN}_(?P<kind>image|velodyne_raw|groundtruth_depth)_(?P<frame>\d{{10}})_image_0(?P<cam>[23])\.png$"
)


def val_name(drive: str, kind: str, frame: int, cam: int) -> str:
    check_choice("selection kind", kind, VAL_FOLDERS)
    if kind == INTRINSICS:
        return f"{drive}_{IMAGE}_{frame:010d}_image_0{cam}.txt"
    return f"{drive}_{kind}_{frame:010d}_image_0{cam}.png"


def anonymous_name(index: int, suffix: str = ".png") -> str:
    return f"{index:010d}{suffix}"


@dataclass(frozen=True)
class SelectionFrame:
    """One validation frame and its files (None: absent); ``index``: its place among the
    ``groundtruth_depth`` files in name order (frames without an image counted)."""

    drive: str
    date: str
    frame: int
    cam: int
    image: Path
    groundtruth: Path
    velodyne: Path | None
    intrinsics: Path | None
    index: int = 0


def selection_frames(root: str | Path) -> tuple[list[SelectionFrame], dict[str, str]]:
    """The frames of a ``val_selection_cropped`` folder, by their ``groundtruth_depth`` files in
    name order, and the ones without an image (file name -> reason)."""
    root = Path(root)
    truth = root / GROUNDTRUTH_DEPTH
    if not truth.is_dir():
        raise KittiFormatError(root, f"expected a {VAL_SELECTION} folder with {GROUNDTRUTH_DEPTH}/ (no such folder)")
    frames, missing = [], {}
    for index, path in enumerate(sorted(truth.glob("*.png"))):
        m = _VAL_NAME.match(path.name)
        if m is None or m["kind"] != GROUNDTRUTH_DEPTH:
            raise KittiFormatError(path, "expected a name <drive>_groundtruth_depth_<frame:010d>_image_0<2|3>.png")
        drive, frame, cam = m["drive"], int(m["frame"]), int(m["cam"])
        image = root / IMAGE / val_name(drive, IMAGE, frame, cam)
        if not image.is_file():
            missing[path.name] = f"no {IMAGE}/{image.name}"
            continue
        velodyne, intrinsics = (root / k / val_name(drive, k, frame, cam) for k in (VELODYNE_RAW, INTRINSICS))
        velodyne, intrinsics = (p if p.is_file() else None for p in (velodyne, intrinsics))
        frames.append(SelectionFrame(drive, m["date"], frame, cam, image, path, velodyne, intrinsics, index))
    return frames, missing


def write_intrinsics(path: Path, K: np.ndarray) -> None:
    """Write a 3 x 3 K as the layout's one line of nine numbers, atomically."""
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K: expected (3, 3), got {K.shape}")
    write_text_atomic(path, " ".join(f"{v:.6e}" for v in K.ravel()) + "\n")


def read_intrinsics(path: str | Path) -> np.ndarray:
    """The (3, 3) K of an intrinsics file (KittiFormatError: not nine numbers)."""
    try:
        values = np.array(Path(path).read_text().split(), dtype=np.float64)
    except (OSError, ValueError) as e:
        raise KittiFormatError(path, f"expected nine numbers (a 3 x 3 K, row-major) ({e})") from None
    if values.size != 9:
        raise KittiFormatError(path, f"expected nine numbers (a 3 x 3 K, row-major), got {values.size}")
    return values.reshape(3, 3)
