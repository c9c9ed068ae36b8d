"""Fixtures of the cache tests: drives of any length made by linking the synthetic drive's files."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from kittiprep.io.layout import depth_map_path

ANNOTATED_FRAMES = (5, 6)  # the synthetic drive's frames with annotated maps


def link_drive(src_out: Path, dst: Path, n_frames: int, drive: str = "9001", date: str = "2011_09_26") -> str:
    """Images and annotated maps of ``n_frames`` frames, frame k linking the synthetic frame 5 + k % 2.

    Writes ``dst/raw/<date>/<drive>/image_0{2,3}/data`` (calibration copied) and
    ``dst/annotated/train/<drive>/proj_depth/groundtruth/image_0{2,3}``; enough for the
    ``annotated`` source, not for the LiDAR ones. Returns the drive folder name.
    """
    name = f"{date}_drive_{drive}_sync"
    src_date = src_out / "raw" / date
    src_drive = next(src_date.glob("*_sync"))
    (dst / "raw" / date).mkdir(parents=True, exist_ok=True)
    for calib in src_date.glob("calib_*.txt"):
        shutil.copy(calib, dst / "raw" / date / calib.name)
    for cam in (2, 3):
        images = dst / "raw" / date / name / f"image_0{cam}" / "data"
        images.mkdir(parents=True)
        maps = depth_map_path(dst / "annotated", name, "groundtruth", cam, 0, "train").parent
        maps.mkdir(parents=True, exist_ok=True)
        for k in range(n_frames):
            src_frame = ANNOTATED_FRAMES[k % 2]
            os.symlink(src_drive / f"image_0{cam}" / "data" / f"{src_frame:010d}.png", images / f"{k:010d}.png")
            os.symlink(
                depth_map_path(
                    src_out / "data_depth_annotated", src_drive.name, "groundtruth", cam, src_frame, "train"
                ),
                maps / f"{k:010d}.png",
            )
    return name


def _linked_cache(synth_drive, tmp_path_factory, n_frames: int, **options) -> tuple[Path, Path, Path]:
    from kittiprep.cache.build import build_cache
    from kittiprep.cache.config import CacheConfig

    cfg, _ = synth_drive
    root = tmp_path_factory.mktemp("linked_cache")
    link_drive(cfg.out, root, n_frames)
    path = root / "cache.h5"
    build_cache(CacheConfig(raw=root / "raw", out=path, annotated=root / "annotated", **options), progress=False)
    return path, root / "raw", root / "annotated"


@pytest.fixture(scope="module")
def linked40(synth_drive, tmp_path_factory):
    """A 40-frame linked drive and its cache (``jobs=2``), built once per test module:
    ``(raw root, annotated root, cache path)``."""
    path, raw, annotated = _linked_cache(synth_drive, tmp_path_factory, 40, jobs=2)
    return raw, annotated, path


@pytest.fixture(scope="module")
def small_cache(synth_drive, tmp_path_factory):
    """A 4-sample cache at 64 x 128 from a linked drive, built once per test module:
    ``(cache path, raw root, annotated root)``."""
    return _linked_cache(synth_drive, tmp_path_factory, 4, height=64, width=128, jobs=1)


@pytest.fixture()
def linked(synth_drive, tmp_path):
    """A factory: ``linked(n_frames, drive="9001")`` -> (raw root, annotated root, drive name)."""
    cfg, _ = synth_drive

    def make(n_frames: int, drive: str = "9001") -> tuple[Path, Path, str]:
        name = link_drive(cfg.out, tmp_path / "data", n_frames, drive)
        return tmp_path / "data" / "raw", tmp_path / "data" / "annotated", name

    return make


def read_datasets(path) -> dict[str, np.ndarray]:
    """Every dataset of an HDF5 file, read whole."""
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def same_array(a: np.ndarray, b: np.ndarray) -> bool:
    """Same dtype, shape and bytes (values, for variable-length strings)."""
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    return a.tolist() == b.tolist() if a.dtype.kind == "O" else a.tobytes() == b.tobytes()


def assert_same_datasets(a_path, b_path) -> None:
    """Both files hold the same datasets with the same bytes."""
    a, b = read_datasets(a_path), read_datasets(b_path)
    assert a.keys() == b.keys()
    for name in a:
        assert same_array(a[name], b[name]), name


@pytest.fixture()
def cache_io():
    """The helpers above, for the tests: ``(read_datasets, assert_same_datasets)``."""
    return read_datasets, assert_same_datasets
