"""kittiprep inspect: every planted gap reported, in text and JSON; the disk estimate from the schema."""

from __future__ import annotations

import json
import re
import shutil

import pytest

from kittiprep.cli import main
from kittiprep.io.layout import DrivePaths
from kittiprep.testing import link_copy_drive, write_split

PNG, JPG, GAPS, NO_OXTS = "9001", "9002", "9003", "9004"  # as conftest.py builds them


@pytest.fixture()
def planted(layouts, tmp_path):
    """The four layout drives, plus: image_03 of frame 8 missing and a truncated last image_02 in
    the .jpg drive, a second date lacking calib_imu_to_velo.txt, no annotated maps for the
    OXTS-less drive, and a split naming a drive that is not there."""
    cfg, root, drives = layouts
    raw = tmp_path / "raw"
    mine = {d: link_copy_drive(p, raw, d) for d, p in drives.items()}
    mine[JPG] = DrivePaths(mine[JPG].root, "jpg")
    mine[JPG].image(3, 8).unlink()
    last = mine[JPG].image(2, 11)
    data = last.read_bytes()
    last.unlink()
    last.write_bytes(data[: len(data) // 2])
    other = raw / "2011_09_28"
    other.mkdir()
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt"):
        shutil.copy(mine[PNG].date_dir / name, other / name)
    shutil.copytree(mine[PNG].root, other / "2011_09_28_drive_0001_sync", symlinks=True)
    annotated = tmp_path / "annotated" / "val"
    annotated.mkdir(parents=True)
    for d in (PNG, JPG, GAPS):
        (annotated / mine[d].name).symlink_to(root / "annotated" / "train" / drives[d].name)
    absent = DrivePaths(raw / cfg.date / f"{cfg.date}_drive_0042_sync")
    split = write_split(tmp_path / "split.txt", [mine[PNG], mine[JPG], mine[GAPS], mine[NO_OXTS], absent], (5, 6, 8))
    return raw, tmp_path / "annotated", split, mine


def test_inspect_reports_every_planted_gap(planted, capsys):
    raw, annotated, split, drives = planted
    assert (
        main(["inspect", str(raw), "--annotated", str(annotated), "--split", str(split), "--resolution", "128x256"])
        == 0
    )
    text = capsys.readouterr().out
    assert "2 dates, 5 drives, 60 frames (scans 58, image_02 60, image_03 59)" in text
    assert "2011_09_26       4       48  1242x375         fx 721.5377, 1242x375    jpg 1, png 3" in text
    assert "2011_09_28       1       12  1242x375         fx 721.5377, 1242x375 (missing imu_to_velo) png 1" in text
    assert (
        f"{drives[JPG].name}: no image_03 1 (frames 8); 1 bad image headers (first: {drives[JPG].image(2, 11)}: not a complete .jpg file)"
        in text
    )
    assert f"{drives[GAPS].name}: no scan 2 (frames 3, 6)" in text
    assert (
        f"{drives[NO_OXTS].name}: no OXTS data (oxts/data is missing): projected without motion compensation; no annotated maps"
        in text
    )
    assert "2011_09_28_drive_0001_sync: no annotated maps" in text
    assert "annotated maps (" in text and "3 of 5 drives (val 3), 6 frames (image_02)" in text
    # 15 split frames: 3 of a drive not there; frame 8 has no annotated map (5 and 6 have), nor image_03 in JPG;
    # 6 of GAPS has no scan; NO_OXTS has no annotated maps.
    assert "project                 10   not: drive not in the raw root 3, no image_03 1, no scan 1" in text
    assert (
        "audit-occlusions         5   not: drive not in the raw root 3, no annotated map 6, no image_03 1, no scan 1"
        in text
    )
    assert "cache annotated          6   not: drive not in the raw root 3, no annotated map 6, no image_03 1" in text
    assert "cache raw               10   not: drive not in the raw root 3, no image_03 1, no scan 1" in text
    assert "evaluate                 6   not: drive not in the raw root 3, no annotated map 6" in text
    # The density is measured on three of the six frames at 128 x 256, made as the cache makes them.
    assert re.search(
        r"cache \(annotated, 128x256\): 6 samples x 0\.\d\d MiB = \d\.\d MiB "
        r"\(target density \d\d\.\d%, measured on 3 of its frames at 128x256; at most",
        text,
    ), text

    assert main(["inspect", str(raw), "--annotated", str(annotated), "--split", str(split), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    by_name = {d["drive"]: d for d in doc["drives"]}
    assert by_name[drives[GAPS].name]["missing"] == {"3": "no scan", "6": "no scan"}
    assert (
        by_name[drives[JPG].name]["missing"] == {"8": "no image_03"} and by_name[drives[JPG].name]["image_ext"] == "jpg"
    )
    assert by_name[drives[NO_OXTS].name]["oxts"] is None and by_name[drives[NO_OXTS].name]["annotated"] is None
    assert doc["dates"]["2011_09_28"]["calib_missing"] == ["calib_imu_to_velo.txt"]
    assert doc["stages"]["cache annotated"] == {
        "usable": 6,
        "not_usable": {"drive not in the raw root": 3, "no annotated map": 6, "no image_03": 1},
    }
    assert doc["cache_disk"]["samples"] == 6 and doc["cache_disk"]["height"] == 256  # the cache's default resolution


def test_inspect_disk_of_every_source(planted, capsys):
    """Each source's cache holds the frames all the stages it reads can use, at its density."""
    raw, annotated, split, _ = planted
    samples = {}
    for source in ("annotated", "raw", "filtered", "audited"):
        assert (
            main(
                [
                    "inspect",
                    str(raw),
                    "--annotated",
                    str(annotated),
                    "--split",
                    str(split),
                    "--source",
                    source,
                    "--json",
                ]
            )
            == 0
        )
        disk = json.loads(capsys.readouterr().out)["cache_disk"]
        samples[source] = disk["samples"]
        assert disk["source"] == source and disk["density_frames"] == 3 and 0 < disk["target_fraction"] < 1
    # audited needs an annotated map (6 frames) and a scan: the annotated frame without one is out
    assert samples == {"annotated": 6, "raw": 10, "filtered": 10, "audited": 5}
    assert main(["inspect", str(raw), "--split", str(split), "--source", "audited"]) == 2
    assert "source 'audited' reads the annotated maps: give their root (--annotated)" in capsys.readouterr().err


def test_inspect_all_headers_and_errors(planted, tmp_path, capsys):
    raw, annotated, split, drives = planted
    bad = drives[PNG].image(3, 4)
    bad.unlink()
    bad.write_bytes(b"\x89PNG not really")
    assert main(["inspect", str(raw)]) == 0
    assert str(bad) not in capsys.readouterr().out  # a middle frame: only --all-headers reads it
    assert main(["inspect", str(raw), "--all-headers", "--json"]) == 0
    problems = {d["drive"]: d["header_problems"] for d in json.loads(capsys.readouterr().out)["drives"]}
    assert problems[drives[PNG].name] == [f"{bad}: not a complete .png file"]
    assert main(["inspect", str(tmp_path / "nowhere")]) == 2
    assert "raw data root does not exist" in capsys.readouterr().err


def test_inspect_evaluate_needs_the_cameras_the_split_names(planted, tmp_path, capsys):
    """``l`` names camera 2, ``r`` camera 3: evaluate needs the image and annotated map of each camera a frame's lines name."""
    raw, annotated, _, drives = planted
    png = drives[PNG]
    png.image(3, 5).unlink()
    png.image(2, 6).unlink()
    split = tmp_path / "sides.txt"
    split.write_text(
        f"{png.date}/{png.name} 5 l\n{png.date}/{png.name} 6 r\n{png.date}/{png.name} 7 l\n{png.date}/{png.name} 5 r\n"
    )
    assert main(["inspect", str(raw), "--annotated", str(annotated), "--split", str(split), "--json"]) == 0
    stages = json.loads(capsys.readouterr().out)["stages"]
    # frame 5 (l and r) lacks image_03; frame 6 (r) has image_03 and its map; frame 7 (l) has no annotated map
    assert stages["evaluate"] == {"usable": 1, "not_usable": {"no annotated map": 1, "no image_03": 1}}
    assert stages["cache annotated"] == {
        "usable": 0,
        "not_usable": {"no annotated map": 1, "no image_02": 1, "no image_03": 1},
    }
