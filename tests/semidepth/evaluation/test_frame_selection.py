"""Which images an evaluation scores: a right-image split line is camera 3 against camera 3's
truth, named with its side; absent frames are listed with their reason; nothing to score is one line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from kittiprep.io.frame_selection import find_frames, selected_refs
from kittiprep.io.splits import FrameRef, parse_split_text
from semidepth.cli import main
from semidepth.evaluation.frames import Frames, items_from_split
from semidepth.evaluation.report import Evaluation, Running
from semidepth.evaluation.run import evaluate_checkpoint

ON_CPU = Evaluation(running=Running(device="cpu", progress=False))

KITTI_REAL = Path(__file__).resolve().parents[3].parent / "shared" / "kitti_real"
REAL_DRIVE = "2011_09_26/2011_09_26_drive_0001_sync"


def test_split_lines_name_their_cameras():
    split = parse_split_text(
        "2011_09_26/2011_09_26_drive_0001_sync 25 r\n2011_09_26/2011_09_26_drive_0001_sync 25 l\n"
        "2011_09_26/2011_09_26_drive_0001_sync 5\n2011_09_26/2011_09_26_drive_0001_sync 25 r\n"
    )
    assert [(f.frame, f.cams) for f in split.frames] == [(25, (3, 2)), (5, (2,))]
    assert split.duplicates == 2


def test_frames_found_and_missing_with_reasons(synth_drive, tmp_path):
    cfg, _ = synth_drive
    raw = tmp_path / "raw"
    shutil.copytree(cfg.out / "raw", raw)
    drive = raw / cfg.date / cfg.drive_name
    (drive / "image_03" / "data" / "0000000002.png").unlink()
    refs = [FrameRef(cfg.date, cfg.drive_name, f) for f in (1, 2)] + [
        FrameRef(cfg.date, "2011_09_26_drive_0099_sync", 0)
    ]
    found, missing = find_frames(raw, refs)
    assert [f.ref.frame for f in found] == [1] and found[0].image(3) == drive / "image_03" / "data" / "0000000001.png"
    assert [(r.frame, why) for r, why in missing] == [(2, "no image_03"), (0, "drive not in the raw root")]
    left_only, _ = find_frames(raw, refs[1:2], (2,))
    assert [f.ref.frame for f in left_only] == [2]  # only the cameras asked for are needed
    refs, selection = selected_refs(raw, drives=(cfg.drive_name,))
    chosen, missing = find_frames(raw, refs)
    assert len(chosen) + len(missing) == 12 and [(r.key, why) for r, why in missing] == [
        (f"{cfg.date}/{cfg.drive_name} 2", "no image_03")
    ]
    assert selection == {"drives": [cfg.drive_name], "frames": 12}


def test_right_image_lines_are_scored_on_camera_3(synth_drive, tiny_model, tmp_path):
    cfg, _ = synth_drive
    raw, annotated = tmp_path / "raw", cfg.out / "data_depth_annotated"
    shutil.copytree(cfg.out / "raw", raw)
    (raw / cfg.date / cfg.drive_name / "image_02" / "data" / "0000000006.png").unlink()  # a partial download
    split = tmp_path / "split.txt"
    name = f"{cfg.date}/{cfg.drive_name}"
    split.write_text(f"{name} 5 l\n{name} 5 r\n{name} 6 l\n{name} 6 r\n{name} 4 r\n")
    items, missing = items_from_split(raw, annotated, split, cfg.out / "truth")
    assert [(i.name, i.cam) for i in items] == [(f"{name} 5 l", 2), (f"{name} 5 r", 3), (f"{name} 6 r", 3)]
    right = items[1]
    assert right.image.parts[-3:] == ("image_03", "data", "0000000005.png")
    assert right.gt.parts[-2:] == ("image_03", "0000000005.png") and right.dense.parts[-2:] == (
        "image_03",
        "0000000005.png",
    )
    assert missing == {f"{name} 6 l": "no image_02", f"{name} 4 r": "no annotated map"}
    out = tmp_path / "metrics.json"
    report = evaluate_checkpoint(tiny_model, Frames(items, missing), ON_CPU, out)
    rows = {r["name"]: r for r in json.loads(out.read_text())["per_image"]}
    assert rows[f"{name} 5 r"]["cam"] == 3 and rows[f"{name} 5 l"]["cam"] == 2
    assert rows[f"{name} 5 r"]["sparse"]["abs_rel"] != rows[f"{name} 5 l"]["sparse"]["abs_rel"]
    assert report.to_json()["missing"] == missing


def test_a_split_with_nothing_to_score_is_one_line(synth_drive, tiny_model, tmp_path, capsys):
    cfg, _ = synth_drive
    split = tmp_path / "split.txt"
    split.write_text(f"{cfg.date}/{cfg.drive_name} 3 l\n{cfg.date}/2011_09_26_drive_0099_sync 1 l\n")
    assert (
        main(
            [
                "evaluate",
                "--checkpoint",
                str(tiny_model),
                "--raw",
                str(cfg.out / "raw"),
                "--annotated",
                str(cfg.out / "data_depth_annotated"),
                "--split",
                str(split),
                "--device",
                "cpu",
                "--quiet",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err == (
        f"semidepth evaluate: error: {split}: none of its 2 images has an image and ground truth to score "
        f"(e.g. {cfg.date}/{cfg.drive_name} 3 l: no annotated map)\n"
    )


def test_real_right_image_is_scored_against_its_own_truth(tiny_model, tmp_path):
    if not (KITTI_REAL / "raw" / REAL_DRIVE).is_dir():
        pytest.skip(f"real KITTI frames not found at {KITTI_REAL} (they live outside the repository, in ../shared)")
    split = tmp_path / "split.txt"
    split.write_text(f"{REAL_DRIVE} 25 l\n{REAL_DRIVE} 25 r\n")
    items, missing = items_from_split(KITTI_REAL / "raw", KITTI_REAL / "data_depth_annotated", split)
    assert missing == {} and [(i.name, i.cam) for i in items] == [(f"{REAL_DRIVE} 25 l", 2), (f"{REAL_DRIVE} 25 r", 3)]
    assert items[1].image.parts[-3] == "image_03" and items[1].gt.parts[-2] == "image_03"
    report = evaluate_checkpoint(tiny_model, Frames(items, missing), ON_CPU)
    left, right = report.per_image
    assert (left["name"], right["name"]) == (f"{REAL_DRIVE} 25 l", f"{REAL_DRIVE} 25 r")
    assert left["sparse"]["abs_rel"] != right["sparse"]["abs_rel"]
