"""``kittiprep selection-mirror`` writes both layouts whole or not at all: a missing scan, an
image smaller than the KB window or an existing folder leave nothing behind."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from kitbase.errors import KittiFormatError
from kittiprep.io.images import write_rgb
from kittiprep.io.selection import TEST_PREDICTION, VAL_SELECTION
from kittiprep.selection_mirror import write_selection_mirror

REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "kitti_real"
DATE, DRIVE = "2011_09_26", "2011_09_26_drive_0001_sync"
pytestmark = pytest.mark.skipif(
    not (REAL / "raw" / DATE / DRIVE).is_dir(), reason=f"real KITTI frames not found at {REAL}"
)


def _tree(tmp_path: Path, frames: tuple[int, ...] = (5, 25)) -> tuple[Path, Path]:
    """A raw root and an annotated root of symbolic links to a few real frames (both scans)."""
    src = REAL / "raw" / DATE
    raw, annotated = tmp_path / "raw", tmp_path / "annotated"
    drive = raw / DATE / DRIVE
    for sub in ("image_02/data", "velodyne_points/data"):
        (drive / sub).mkdir(parents=True)
    for calib in src.glob("calib_*.txt"):
        os.symlink(calib, raw / DATE / calib.name)
    maps_src = REAL / "data_depth_annotated" / "train" / DRIVE / "proj_depth" / "groundtruth" / "image_02"
    maps = annotated / "train" / DRIVE / "proj_depth" / "groundtruth" / "image_02"
    maps.mkdir(parents=True)
    for frame in frames:
        name = f"{frame:010d}"
        os.symlink(src / DRIVE / "image_02" / "data" / f"{name}.png", drive / "image_02" / "data" / f"{name}.png")
        os.symlink(
            src / DRIVE / "velodyne_points" / "data" / f"{name}.bin", drive / "velodyne_points" / "data" / f"{name}.bin"
        )
        os.symlink(maps_src / f"{name}.png", maps / f"{name}.png")
    return raw, annotated


def test_a_missing_scan_leaves_nothing(tmp_path):
    raw, annotated = _tree(tmp_path)
    (raw / DATE / DRIVE / "velodyne_points" / "data" / "0000000025.bin").unlink()  # the second frame's
    out = tmp_path / "depth_selection"
    with pytest.raises(KittiFormatError, match=r"0000000025\.bin: scan missing"):
        write_selection_mirror(raw, annotated, out, (DRIVE,))
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["annotated", "raw"]


def test_an_image_smaller_than_the_window_is_named_and_leaves_nothing(tmp_path):
    raw, annotated = _tree(tmp_path)
    small = raw / DATE / DRIVE / "image_02" / "data" / "0000000025.png"
    small.unlink()
    write_rgb(small, np.zeros((300, 1000, 3), np.uint8))
    out = tmp_path / "depth_selection"
    with pytest.raises(KittiFormatError, match=r"0000000025\.png: KB crop: expected an image of at least 1216x352"):
        write_selection_mirror(raw, annotated, out, (DRIVE,))
    assert not out.exists()


def test_an_existing_test_folder_is_refused_before_the_val_folder_is_made(tmp_path):
    raw, annotated = _tree(tmp_path)
    out = tmp_path / "depth_selection"
    (out / TEST_PREDICTION).mkdir(parents=True)
    with pytest.raises(FileExistsError, match=TEST_PREDICTION):
        write_selection_mirror(raw, annotated, out, (DRIVE,))
    assert sorted(p.name for p in out.iterdir()) == [TEST_PREDICTION]
    (out / TEST_PREDICTION).rmdir()
    done = write_selection_mirror(raw, annotated, out, (DRIVE,))
    assert (done.val_frames, done.test_images) == (2, 2)
    assert sorted(p.name for p in out.iterdir()) == [TEST_PREDICTION, VAL_SELECTION]
