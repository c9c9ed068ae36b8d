"""Fixtures of the layout tests: drives as users have them, linked from the synthetic drive."""

from __future__ import annotations

import shutil

import pytest

from kittiprep.io.layout import DrivePaths
from kittiprep.testing import convert_images_to_jpg, link_copy_drive

PNG, JPG, GAPS, NO_OXTS = "9001", "9002", "9003", "9004"  # the drives' numbers (tests use the same literals)


@pytest.fixture(scope="module")
def layouts(synth_drive, tmp_path_factory):
    """Four drives linked from the synthetic one: as is, .jpg images, scans of frames 3 and 6
    missing (6 is annotated), no oxts/ folder; annotated maps for all four."""
    cfg, _ = synth_drive
    root = tmp_path_factory.mktemp("layouts")
    src = DrivePaths(cfg.out / "raw" / cfg.date / cfg.drive_name)
    drives = {d: link_copy_drive(src, root / "raw", d) for d in (PNG, JPG, GAPS, NO_OXTS)}
    drives[JPG] = convert_images_to_jpg(drives[JPG])
    for frame in (3, 6):
        drives[GAPS].scan(frame).unlink()
    shutil.rmtree(drives[NO_OXTS].root / "oxts")
    ann_src = cfg.out / "data_depth_annotated" / "train" / cfg.drive_name
    for d in drives:
        (root / "annotated" / "train").mkdir(parents=True, exist_ok=True)
        (root / "annotated" / "train" / drives[d].name).symlink_to(ann_src)
    return cfg, root, drives
