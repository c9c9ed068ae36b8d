"""KITTI's depth-selection layouts written from raw drives (``kittiprep selection-mirror``).

``val_selection_cropped``: every annotated map whose raw image exists, with the image, the scan
projected into its camera (camera z, nearest point per pixel; not motion-compensated, unlike
KITTI's) and K, all cut to the KB window (:func:`kitbase.protocol.kb_window`).
``test_depth_prediction_anonymous``: the left images of the named drives, cut, numbered in drive
and frame order, with K. Both folders are new and appear whole or not at all.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kitbase.atomic import atomic_path
from kitbase.errors import KittiFormatError, require_roots
from kitbase.protocol import check_kb_size, kb_cut, kb_window
from kittiprep.calibration import load_calibration
from kittiprep.geometry.lidar_truth import lidar_truth_map
from kittiprep.io import selection
from kittiprep.io.images import colour_image_header, read_depth_png, read_rgb, write_depth_png, write_rgb
from kittiprep.io.layout import ANNOTATED_MAP_RE, DrivePaths
from kittiprep.io.velodyne import read_scan


def window_K(K: np.ndarray, height: int, width: int) -> np.ndarray:
    """(3, 3) K of the KB window of a ``height`` x ``width`` image: the principal point moves by its corner."""
    top, left = kb_window(height, width)
    out = np.array(K, dtype=np.float64)
    out[0, 2] -= left
    out[1, 2] -= top
    return out


@dataclass(frozen=True)
class SelectionMirror:
    """What :func:`write_selection_mirror` wrote: the two folders and their frame counts."""

    val: Path
    test: Path
    val_frames: int
    test_images: int

    def summary(self) -> str:
        return (
            f"{self.val}: {self.val_frames} frames (image, velodyne_raw, groundtruth_depth, intrinsics)\n"
            f"{self.test}: {self.test_images} images (image, intrinsics)"
        )


def _annotated_maps(annotated: Path) -> list[tuple[str, str, int, int, Path]]:
    """``(date, drive, frame, cam, map)`` of every annotated map, sorted."""
    found = []
    for path in sorted(annotated.glob("*/*/proj_depth/groundtruth/image_0*/*.png")):
        m = ANNOTATED_MAP_RE.search(path.relative_to(annotated).as_posix())
        if m is not None:
            found.append((m["date"], m["drive"], int(m["frame"]), int(m["cam"]), path))
    return found


def _check_input(image: Path, scan: Path | None = None) -> None:
    """Refuse an image unreadable or smaller than the window, or (validation) a missing scan."""
    header = colour_image_header(image)
    if header is None:
        raise KittiFormatError(image, "expected a readable image (its header could not be read)")
    check_kb_size(image, header[1], header[0])
    if scan is not None and not scan.is_file():
        raise KittiFormatError(scan, "scan missing (the frame's velodyne_raw is made from it)")


def write_selection_mirror(raw: Path, annotated: Path, out: Path, test_drives: tuple[str, ...]) -> SelectionMirror:
    """Write ``out/val_selection_cropped`` and ``out/test_depth_prediction_anonymous`` (``out``: KITTI's
    ``depth_selection/``) from ``raw`` and the ``annotated`` maps' root; ``test_drives`` make the test
    layout. Every input is checked first and the layouts renamed into place at the end: a failure
    leaves neither (nor ``out``, when it did not exist). KittiFormatError: a root missing, no annotated
    map with its raw image, a test drive not in ``raw``, a validation frame without its scan, or an
    image unreadable or smaller than the window. FileExistsError: a layout's folder exists."""
    require_roots((raw, "raw data root"), (annotated, "annotated maps' root"))
    val, test = Path(out) / selection.VAL_SELECTION, Path(out) / selection.TEST_PREDICTION
    for folder in (val, test):
        if folder.exists():
            raise FileExistsError(f"{folder}: already exists; give a new --out")
    found = _annotated_maps(Path(annotated))
    maps = [(d, n, f, c, p) for d, n, f, c, p in found if DrivePaths.in_raw(raw, d, n).image(c, f).is_file()]
    if not maps:
        raise KittiFormatError(annotated, "no annotated map has its raw image under --raw")
    drives = []
    for name in test_drives:
        hits = sorted(Path(raw).glob(f"*/{name}"))
        if not hits:
            raise KittiFormatError(Path(raw) / name, "test drive not in the raw root")
        drives.append(DrivePaths.in_raw(raw, hits[0].parent.name, name))
    for date, drive, frame, cam, _ in maps:
        paths = DrivePaths.in_raw(raw, date, drive)
        _check_input(paths.image(cam, frame), paths.scan(frame))
    for paths in drives:
        for frame in paths.image_frames(2):
            _check_input(paths.image(2, frame))
    created = not Path(out).exists()
    Path(out).mkdir(parents=True, exist_ok=True)
    try:
        with atomic_path(val) as val_tmp, atomic_path(test) as test_tmp:
            _write_val(raw, maps, val_tmp)
            images = _write_test(drives, test_tmp)
    except BaseException:
        if created and not any(Path(out).iterdir()):
            Path(out).rmdir()
        raise
    return SelectionMirror(val, test, len(maps), images)


def _write_val(raw: Path, maps: list[tuple[str, str, int, int, Path]], val: Path) -> None:
    for name in selection.VAL_FOLDERS:
        (val / name).mkdir(parents=True)
    for date, drive, frame, cam, map_path in maps:
        paths = DrivePaths.in_raw(raw, date, drive)
        calib = load_calibration(paths.date_dir)
        rgb = read_rgb(paths.image(cam, frame))
        height, width = rgb.shape[:2]
        truth = read_depth_png(map_path, (width, height))
        scan = lidar_truth_map(read_scan(paths.scan(frame)), calib, cam, "camera_z")
        name = {f: val / f / selection.val_name(drive, f, frame, cam) for f in selection.VAL_FOLDERS}
        write_rgb(name[selection.IMAGE], np.ascontiguousarray(kb_cut(rgb)))
        write_depth_png(name[selection.GROUNDTRUTH_DEPTH], np.ascontiguousarray(kb_cut(truth)))
        write_depth_png(name[selection.VELODYNE_RAW], np.ascontiguousarray(kb_cut(scan)))
        selection.write_intrinsics(name[selection.INTRINSICS], window_K(calib.K(cam), height, width))


def _write_test(drives: list[DrivePaths], test: Path) -> int:
    for name in selection.TEST_FOLDERS:
        (test / name).mkdir(parents=True)
    index = 0
    for paths in drives:
        calib = load_calibration(paths.date_dir)
        for frame in paths.image_frames(2):
            rgb = read_rgb(paths.image(2, frame))
            write_rgb(test / selection.IMAGE / selection.anonymous_name(index), np.ascontiguousarray(kb_cut(rgb)))
            K = window_K(calib.K(2), *rgb.shape[:2])
            selection.write_intrinsics(test / selection.INTRINSICS / selection.anonymous_name(index, ".txt"), K)
            index += 1
    return index
