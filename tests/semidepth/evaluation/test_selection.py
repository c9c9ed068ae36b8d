"""KITTI's depth-selection layouts on the real frames: the mirror's validation folder scores as
the same frames through --split, the KB crop, and a submission folder that keeps the devkit's
rules."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from kitbase.protocol import kb_window
from kittiprep.cli import main as kittiprep
from kittiprep.io.images import read_depth_png, read_rgb
from kittiprep.io.selection import read_intrinsics, selection_frames
from semidepth.cli import main

REAL = Path(__file__).resolve().parents[3].parent / "shared" / "kitti_real"
D1 = "2011_09_26/2011_09_26_drive_0001_sync"
pytestmark = pytest.mark.skipif(
    not (REAL / "raw" / D1).is_dir(), reason=f"real KITTI frames not found at {REAL} (../shared)"
)
RAW, ANNOT = str(REAL / "raw"), str(REAL / "data_depth_annotated")
TEST_DRIVE = "2011_09_30_drive_0016_sync"  # 26 frames at 1226 x 370


@pytest.fixture(scope="module")
def mirror(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("selection") / "depth_selection"
    assert (
        kittiprep(
            ["selection-mirror", "--raw", RAW, "--annotated", ANNOT, "--out", str(out), "--test-drives", TEST_DRIVE]
        )
        == 0
    )
    return out


def test_mirror_cuts_the_kb_window_with_its_K(mirror):
    frames, missing = selection_frames(mirror / "val_selection_cropped")
    assert missing == {} and len(frames) == 6  # frames 5, 25, 45, both cameras
    f = frames[0]
    assert f.image.name == "2011_09_26_drive_0001_sync_image_0000000005_image_02.png"
    assert f.groundtruth.name == "2011_09_26_drive_0001_sync_groundtruth_depth_0000000005_image_02.png"
    full = read_rgb(REAL / "raw" / D1 / "image_02" / "data" / "0000000005.png")
    top, left = kb_window(*full.shape[:2])
    assert (top, left) == (23, 13)
    np.testing.assert_array_equal(read_rgb(f.image), full[23:375, 13:1229])
    truth = read_depth_png(
        REAL
        / "data_depth_annotated"
        / "train"
        / D1.split("/")[1]
        / "proj_depth"
        / "groundtruth"
        / "image_02"
        / "0000000005.png"
    )
    np.testing.assert_array_equal(read_depth_png(f.groundtruth), truth[23:375, 13:1229])
    K = read_intrinsics(f.intrinsics)
    assert (
        K[0, 2] == pytest.approx(609.5593 - 13)
        and K[1, 2] == pytest.approx(172.854 - 23)
        and K[0, 0] == pytest.approx(721.5377)
    )
    assert read_depth_png(f.velodyne).shape == (352, 1216) and (read_depth_png(f.velodyne) > 0).sum() > 10_000


def test_selection_scores_as_the_same_frames_through_the_split(mirror, tiny_model, tmp_path, capsys):
    split = tmp_path / "split.txt"
    split.write_text("".join(f"{D1} {frame} {side}\n" for frame in (5, 25, 45) for side in "lr"))
    through_split, through_selection = tmp_path / "split.json", tmp_path / "selection.json"
    common = [
        "evaluate",
        "--quiet",
        "--device",
        "cpu",
        "--checkpoint",
        str(tiny_model),
        "--metrics",
        "kitti_prediction",
    ]
    assert (
        main(
            [
                *common,
                "--raw",
                RAW,
                "--annotated",
                ANNOT,
                "--split",
                str(split),
                "--protocol",
                "kitti_benchmark",
                "--out",
                str(through_split),
            ]
        )
        == 0
    )
    assert main([*common, "--selection", str(mirror / "val_selection_cropped"), "--out", str(through_selection)]) == 0
    printed = capsys.readouterr().out
    assert "protocol: kitti_benchmark" in printed and "KB crop" in printed and "silog" in printed
    a, b = json.loads(through_split.read_text()), json.loads(through_selection.read_text())
    assert (
        a["protocol"]["name"] == b["protocol"]["name"] == "kitti_benchmark"
        and b["metric_set"]["name"] == "kitti_prediction"
    )
    rows = {r["name"]: r for r in a["per_image"]}
    assert len(rows) == len(b["per_image"]) == 6
    for r in b["per_image"]:
        assert r["pixels"] == rows[r["name"]]["pixels"]  # the same pixels
        for key, value in r["sparse"].items():
            assert value == pytest.approx(rows[r["name"]]["sparse"][key], rel=1e-5)
    # The Garg crop's fractions are of the full frame: refused on the cut frames.
    assert main([*common, "--selection", str(mirror / "val_selection_cropped"), "--protocol", "semidepth"]) == 2
    assert "already cut to the KB window" in capsys.readouterr().err


def test_kb_crop_feeds_the_window_and_scores_inside_it(tiny_model, tmp_path, capsys):
    split = tmp_path / "split.txt"
    split.write_text(f"{D1} 5 l\n{D1} 25 r\n")
    plain, kb = tmp_path / "plain.json", tmp_path / "kb.json"
    common = [
        "evaluate",
        "--quiet",
        "--device",
        "cpu",
        "--checkpoint",
        str(tiny_model),
        "--raw",
        RAW,
        "--annotated",
        ANNOT,
        "--split",
        str(split),
    ]
    assert main([*common, "--out", str(plain)]) == 0
    assert main([*common, "--kb-crop", "--out", str(kb)]) == 0
    a, b = json.loads(plain.read_text()), json.loads(kb.read_text())
    assert b["protocol"]["name"] == "garg_kb" and b["protocol"]["kb_crop"] is True and a["protocol"]["kb_crop"] is False
    # The Garg crop lies inside the window: the same pixels, another input (the network sees the window alone).
    assert [r["pixels"] for r in a["per_image"]] == [r["pixels"] for r in b["per_image"]]
    assert a["mean"]["sparse"]["abs_rel"] != pytest.approx(b["mean"]["sparse"]["abs_rel"], rel=1e-6)
    assert main([*common, "--protocol", "semidepth", "--kb-crop"]) == 2
    assert "scores without --kb-crop" in capsys.readouterr().err


def test_submission_keeps_the_devkit_rules(mirror, tiny_model, tmp_path, capsys):
    images = sorted((mirror / "test_depth_prediction_anonymous" / "image").glob("*.png"))
    assert len(images) == 26
    out = tmp_path / "submission"
    assert (
        main(
            [
                "predict",
                *map(str, images),
                "--checkpoint",
                str(tiny_model),
                "--device",
                "cpu",
                "--kitti-submission",
                str(out),
            ]
        )
        == 0
    )
    assert "for the benchmark's server" in capsys.readouterr().out
    # The rules of the devkit's readme, checked here on their own: names, count, size, dtype, depth x 256, the zip's root.
    written = sorted(out.iterdir())
    assert [p.name for p in written] == [f"{i:010d}.png" for i in range(26)] == [p.name for p in images]
    for image, path in zip(images, written):
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert raw.dtype == np.uint16 and raw.ndim == 2 and raw.shape == read_rgb(image).shape[:2] == (352, 1216)
        assert (raw > 0).all()  # every pixel has an estimate
    depth = read_depth_png(written[0])
    assert np.array_equal(depth * 256, cv2.imread(str(written[0]), cv2.IMREAD_UNCHANGED).astype(np.float32))
    assert 0.1 <= depth.min() and depth.max() <= 80.0
    with zipfile.ZipFile(tmp_path / "submission.zip") as z:
        assert sorted(z.namelist()) == [p.name for p in images]
    # A depth map as input is refused in one line.
    gt = mirror / "val_selection_cropped" / "groundtruth_depth"
    assert (
        main(["predict", str(next(gt.iterdir())), "--checkpoint", str(tiny_model), "--out", str(tmp_path / "p")]) == 2
    )
    assert "not an 8-bit colour image" in capsys.readouterr().err


def test_colormap_picture_has_a_colour_bar(tiny_model, tmp_path, capsys):
    image = REAL / "raw" / D1 / "image_02" / "data" / "0000000005.png"
    assert (
        main(
            [
                "predict",
                str(image),
                "--checkpoint",
                str(tiny_model),
                "--device",
                "cpu",
                "--out",
                str(tmp_path),
                "--colormap",
            ]
        )
        == 0
    )
    picture = read_rgb(tmp_path / "0000000005_colormap.png")
    assert picture.shape[0] == 375 and picture.shape[1] > 1242  # the image and its bar
    depth = read_depth_png(tmp_path / "0000000005_depth.png")
    assert depth.shape == (375, 1242)
