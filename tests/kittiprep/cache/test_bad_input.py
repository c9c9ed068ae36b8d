"""Bad input: each a clear error, and never a cache (or its temporary file) left behind."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from kitbase.errors import KittiFormatError
from kittiprep.cache.build import build_cache
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.file import open_cache
from kittiprep.cache.writer import partial_path
from kittiprep.cli import main
from kittiprep.io.layout import depth_map_path


def _replace(path, data: bytes) -> None:
    path.unlink()  # a link into the shared synthetic drive: replace it, never write through it
    path.write_bytes(data)


def _nothing_left(out) -> None:
    assert not out.exists(), "a partial cache was left behind"
    assert not partial_path(out).exists(), "a temporary file was left behind"


@pytest.fixture()
def small(linked, tmp_path):
    raw, annotated, name = linked(6)
    out = tmp_path / "out" / "data.h5"
    out.parent.mkdir()
    return raw, annotated, name, out


def _image(raw, name, cam, frame):
    return raw / "2011_09_26" / name / f"image_0{cam}" / "data" / f"{frame:010d}.png"


def _map(annotated, name, cam, frame):
    return depth_map_path(annotated, name, "groundtruth", cam, frame, "train")


def _png(array) -> bytes:
    ok, data = cv2.imencode(".png", array)
    assert ok
    return data.tobytes()


@pytest.mark.parametrize(
    "damage, fragment",
    [
        (
            lambda raw, ann, name: _replace(_image(raw, name, 3, 4), b"\x89PNG garbage"),
            "image of camera 3 is unreadable: not a complete PNG file",
        ),
        (
            lambda raw, ann, name: _replace(_image(raw, name, 2, 2), _image(raw, name, 2, 1).read_bytes()[:5000]),
            "image of camera 2 is unreadable: not a complete PNG file",
        ),
        (
            lambda raw, ann, name: _replace(_image(raw, name, 2, 3), _png(np.zeros((370, 1224, 3), np.uint8))),
            "image of camera 2: expected size 1242x375 (calibration), got 1224x370",
        ),
        (
            lambda raw, ann, name: _replace(_image(raw, name, 3, 3), _png(np.zeros((375, 1242), np.uint8))),
            "expected an 8-bit colour PNG, got bit depth 8, colour type 0",
        ),
        (
            lambda raw, ann, name: _replace(_map(ann, name, 2, 1), _png(np.ones((370, 1224), np.uint16))),
            "expected size 1242x375, got 1224x370",
        ),
        (
            lambda raw, ann, name: _replace(_map(ann, name, 3, 0), _png(np.ones((375, 1242), np.uint8))),
            "expected a single-channel uint16 PNG",
        ),
        (
            lambda raw, ann, name: (raw / "2011_09_26" / "calib_cam_to_cam.txt").unlink(),
            "calib_cam_to_cam.txt: calibration file is missing",
        ),
    ],
)
def test_bad_files_stop_the_build_naming_the_file(small, damage, fragment):
    raw, annotated, name, out = small
    damage(raw, annotated, name)
    with pytest.raises(KittiFormatError) as err:
        build_cache(CacheConfig(raw=raw, out=out, annotated=annotated, jobs=2), progress=False)
    assert fragment in str(err.value), str(err.value)
    _nothing_left(out)


def test_an_image_corrupt_inside_is_found_by_a_worker(small):
    raw, annotated, name, out = small
    path = _image(raw, name, 2, 5)
    data = bytearray(path.read_bytes())
    data[200:20000] = bytes(19800)  # header and trailer intact: only decoding finds it
    _replace(path, bytes(data))
    with pytest.raises(KittiFormatError, match="0000000005.png: image is missing or unreadable"):
        build_cache(CacheConfig(raw=raw, out=out, annotated=annotated, jobs=2), progress=False)
    _nothing_left(out)


def test_split_lines_naming_frames_that_are_not_there_are_reported(small, tmp_path, capsys):
    """A split naming a frame past the drive's end, a drive not downloaded, a frame without an
    annotated map or without an image: each left out with its reason, the rest cached."""
    raw, annotated, name, out = small
    _image(raw, name, 3, 2).unlink()
    split = tmp_path / "split.txt"
    split.write_text(
        f"2011_09_26/{name} 1 l\n2011_09_26/{name} 77 l\n2011_09_26/{name} 2 l\n"
        "2011_09_26/2011_09_26_drive_0042_sync 1 l\n"
    )
    summary = build_cache(CacheConfig(raw=raw, out=out, annotated=annotated, split=split), progress=False)
    assert summary.samples == 1
    assert summary.missing == {
        f"2011_09_26/{name} 77": "no image_02, no image_03",
        f"2011_09_26/{name} 2": "no image_03",
        "2011_09_26/2011_09_26_drive_0042_sync 1": "drive not in the raw root",
    }
    with open_cache(out) as f:
        assert json.loads(f.attrs.values["missing"]) == summary.missing and f.attrs.values["n_missing"] == 3
    assert "frames without targets: 3 (drive not in the raw root 1, no image_02 1, no image_03 2)" in summary.render()
    assert summary.render().splitlines()[0] == (
        f"cache: {out}: 1 frames cached, 3 selected frames skipped (listed below; --strict refuses any skip)"
    )
    # --strict: any skip is an error, before anything is written.
    from kittiprep.cli import main

    strict = tmp_path / "strict.h5"
    assert (
        main(
            [
                "cache",
                "--raw",
                str(raw),
                "--annotated",
                str(annotated),
                "--split",
                str(split),
                "--out",
                str(strict),
                "--strict",
                "--quiet",
            ]
        )
        == 2
    )
    assert (
        f"{split}: 3 of its 4 selected frames would be skipped (the first: 2011_09_26/{name} 77, no image_02, no image_03); "
        "--strict refuses any skip" in capsys.readouterr().err
    )
    _nothing_left(strict)
    split.write_text("2011_09_26/2011_09_26_drive_0042_sync 1 l\n")
    with pytest.raises(ValueError, match="no frame to cache.*2011_09_26_drive_0042_sync 1: drive not in the raw root"):
        build_cache(CacheConfig(raw=raw, out=tmp_path / "none.h5", annotated=annotated, split=split), progress=False)
    _nothing_left(tmp_path / "none.h5")


def test_output_folder_missing_and_existing_output(small, tmp_path, capsys):
    raw, annotated, name, out = small
    args = ["cache", "--raw", str(raw), "--annotated", str(annotated), "--jobs", "1", "--quiet"]
    # A missing output folder is created (after the inputs are checked: bad input leaves nothing).
    assert main([*args, "--out", str(tmp_path / "nowhere" / "data.h5"), "--drives", "2011_09_26_drive_0042_sync"]) == 2
    assert not (tmp_path / "nowhere").exists()
    assert main([*args, "--out", str(tmp_path / "nowhere" / "data.h5")]) == 0
    assert (tmp_path / "nowhere" / "data.h5").is_file()
    out.write_bytes(b"precious")
    assert main([*args, "--out", str(out)]) == 2
    assert "cache already exists (use --overwrite to replace it)" in capsys.readouterr().err
    assert out.read_bytes() == b"precious"
    assert main([*args, "--out", str(out.parent)]) == 2
    assert "output path is a folder" in capsys.readouterr().err
    assert main([*args, "--out", str(out), "--overwrite"]) == 0
    assert "samples 6" in capsys.readouterr().out
    assert out.stat().st_size > 1e6 and not partial_path(out).exists()


def test_missing_roots_and_no_targets(small, tmp_path, capsys):
    raw, annotated, name, out = small
    with pytest.raises(KittiFormatError, match="raw data root does not exist"):
        build_cache(CacheConfig(raw=tmp_path / "none", out=out, annotated=annotated), progress=False)
    with pytest.raises(KittiFormatError, match="annotated maps' root does not exist"):
        build_cache(CacheConfig(raw=raw, out=out, annotated=tmp_path / "none"), progress=False)
    with pytest.raises(KittiFormatError, match="split file does not exist"):
        build_cache(CacheConfig(raw=raw, out=out, annotated=annotated, split=tmp_path / "none.txt"), progress=False)
    shutil.rmtree(annotated / "train")
    (annotated / "train").mkdir()
    with pytest.raises(ValueError, match="no frame to cache: none of the 6 selected frames has annotated targets"):
        build_cache(CacheConfig(raw=raw, out=out, annotated=annotated), progress=False)
    # The LiDAR sources need scans: this drive has images only.
    with pytest.raises(ValueError, match="none of the 6 selected frames has raw targets"):
        build_cache(CacheConfig(raw=raw, out=out, source="raw"), progress=False)
    assert main(["cache", "--raw", str(raw), "--out", str(out), "--annotated", str(annotated), "--quiet"]) == 2
    assert "error: no frame to cache" in capsys.readouterr().err
    _nothing_left(out)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(source="stereo"), "source: expected one of"),
        (dict(source="annotated", annotated=None), "needs the annotated maps' root"),
        (dict(split="s.txt", drives=("2011_09_26_drive_0001_sync",)), "either a split file or a list of drives"),
        (dict(height=0), "height: expected an integer in 1..4096"),
        (dict(width=5000), "width: expected an integer in 1..4096"),
        (dict(jobs=-1), "jobs: expected 0"),
        (dict(velocity_model="warp"), "velocity_model"),
        (dict(occlusion_kernel=4), "occlusion_kernel: expected an odd size"),
        (dict(occlusion_threshold=-1.0), "must be >= 0"),
        (dict(occlusion_method="hpr"), "occlusion_method: expected one of"),
        (dict(out="x.h5.partial"), "temporary files"),
    ],
)
def test_bad_configuration(kwargs, fragment):
    from kittiprep.lidar_maps import ProjectionSpec

    base = dict(raw="raw", out="data.h5", annotated="annotated")
    # The projection's settings are the cache configuration's ProjectionSpec.
    spec_keys = {"velocity_model", "occlusion_kernel", "occlusion_threshold", "occlusion_method"}
    spec = {k: v for k, v in kwargs.items() if k in spec_keys}
    with pytest.raises(ValueError, match=fragment):
        CacheConfig(
            **{**base, **{k: v for k, v in kwargs.items() if k not in spec_keys}},
            **({"projection": ProjectionSpec(**spec)} if spec else {}),
        )


def test_bad_drive_name_on_the_command_line(small, capsys):
    raw, annotated, name, out = small
    assert (
        main(
            [
                "cache",
                "--raw",
                str(raw),
                "--out",
                str(out),
                "--annotated",
                str(annotated),
                "--drives",
                "drive_1",
                "--quiet",
            ]
        )
        == 2
    )
    assert "not a KITTI drive name: 'drive_1'" in capsys.readouterr().err
    _nothing_left(out)
