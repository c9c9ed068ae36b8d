"""semidepth export-gt on the real frames: monodepth2's gt_depths.npz, map for map the truth
evaluation reads, and the record that lets evaluate check the protocol and the lines."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kittiprep.calibration import load_calibration
from kittiprep.geometry.lidar_truth import lidar_truth_map
from kittiprep.io.images import read_depth_png
from kittiprep.io.velodyne import read_scan
from semidepth.cli import main
from semidepth.evaluation.files import read_gt_depths, read_gt_record

REAL = Path(__file__).resolve().parents[3].parent / "shared" / "kitti_real"
D1, D9 = "2011_09_26/2011_09_26_drive_0001_sync", "2011_09_26/2011_09_26_drive_0009_sync"
pytestmark = pytest.mark.skipif(
    not (REAL / "raw" / D1).is_dir(), reason=f"real KITTI frames not found at {REAL} (../shared)"
)
RAW, ANNOT = str(REAL / "raw"), str(REAL / "data_depth_annotated")
MAPS = REAL / "data_depth_annotated" / "train" / "2011_09_26_drive_0001_sync" / "proj_depth" / "groundtruth"


def _split(path: Path, lines: list[str]) -> Path:
    path.write_text("".join(line + "\n" for line in lines))
    return path


def _export(*args: str) -> int:
    return main(["export-gt", "--quiet", *args])


def _evaluate(split: Path, *args: str) -> dict:
    out = split.parent / "metrics.json"
    assert (
        main(
            [
                "evaluate",
                "--quiet",
                "--split",
                str(split),
                "--predictions",
                str(split.parent / "disp.npy"),
                "--scaling",
                "median",
                "--out",
                str(out),
                *args,
            ]
        )
        == 0
    )
    return json.loads(out.read_text())


def test_eigen_export_is_monodepth2s_raw_truth_and_scores_as_the_raw_scan(tmp_path, capsys):
    lines = [f"{D1} 5 l", f"{D1} 25 r", f"{D9} 0000000003 l"]
    split = _split(tmp_path / "split.txt", lines)
    out = tmp_path / "gt_depths.npz"
    assert _export("--protocol", "eigen", "--split", str(split), "--out", str(out)) == 2  # the scans are the raw root's
    assert "give --raw (the scans and calibration of the frames to score)" in capsys.readouterr().err
    assert _export("--protocol", "eigen", "--raw", RAW, "--split", str(split), "--out", str(out)) == 0
    # monodepth2's evaluate_depth.py reads the file so:
    data = np.load(out, fix_imports=True, encoding="latin1", allow_pickle=True)["data"]
    assert data.dtype == object and len(data) == 3
    calib = load_calibration(REAL / "raw" / "2011_09_26")
    for m, (drive, frame, cam) in zip(data, [(D1, 5, 2), (D1, 25, 3), (D9, 3, 2)]):
        scan = read_scan(REAL / "raw" / drive / "velodyne_points" / "data" / f"{frame:010d}.bin")
        assert m.dtype == np.float32 and m.shape == (375, 1242)
        np.testing.assert_array_equal(m, lidar_truth_map(scan, calib, cam, "velodyne_x", "monodepth2"))
    record = read_gt_record(out)
    assert record.protocol == "eigen" and record.lines == (f"{D1} 5 l", f"{D1} 25 r", f"{D9} 3 l")
    assert json.loads(record.truth) == {"kind": "lidar", "lidar_depth": "velodyne_x", "lidar_pixels": "monodepth2"}
    # Scored without --protocol: the file says it; the numbers are the raw scan's under eigen.
    np.save(tmp_path / "disp.npy", np.linspace(0.01, 0.2, 64 * 128, dtype=np.float32).reshape(1, 64, 128))
    from_file = _evaluate(split, "--gt-depths", str(out))
    from_scan = _evaluate(split, "--raw", RAW, "--protocol", "eigen")
    assert from_file["protocol"]["name"] == "eigen" and from_file["protocol"]["exported_for"] == "eigen"
    assert [r["sparse"] for r in from_file["per_image"]] == [r["sparse"] for r in from_scan["per_image"]]
    # The file is the raw scan's truth: a protocol of the annotated maps is refused, in one line.
    capsys.readouterr()
    assert (
        main(
            [
                "evaluate",
                "--quiet",
                "--split",
                str(split),
                "--predictions",
                str(tmp_path / "disp.npy"),
                "--scaling",
                "median",
                "--gt-depths",
                str(out),
                "--protocol",
                "semidepth",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert (
        "holds eigen's truth (raw LiDAR (Velodyne x, monodepth2 export pixels)); --protocol semidepth scores annotated maps"
        in err
    )
    # Another split's lines are refused: the maps are not theirs.
    other = _split(tmp_path / "other.txt", [f"{D1} 5 l", f"{D1} 25 l", f"{D9} 3 l"])
    assert (
        main(
            [
                "evaluate",
                "--quiet",
                "--split",
                str(other),
                "--predictions",
                str(tmp_path / "disp.npy"),
                "--scaling",
                "median",
                "--gt-depths",
                str(out),
            ]
        )
        == 2
    )
    assert (
        f"its entry 1 (of 3, from 0) is the truth of {D1} 25 r; line 2 of {other} names {D1} 25 l"
        in capsys.readouterr().err
    )


def test_annotated_export_serves_both_annotated_protocols(tmp_path):
    split = _split(tmp_path / "split.txt", [f"{D1} 45 l", f"{D1} 5 r"])
    out = tmp_path / "gt.npz"
    assert (
        _export("--protocol", "eigen_benchmark", "--annotated", ANNOT, "--split", str(split), "--out", str(out)) == 0
    )  # no raw root
    maps = read_gt_depths(out, expected=2)
    np.testing.assert_array_equal(maps[0], read_depth_png(MAPS / "image_02" / "0000000045.png"))
    np.testing.assert_array_equal(maps[1], read_depth_png(MAPS / "image_03" / "0000000005.png"))
    np.save(tmp_path / "disp.npy", np.full((1, 64, 128), 0.05, dtype=np.float32))
    named = _evaluate(split, "--gt-depths", str(out))
    assert named["protocol"]["name"] == "eigen_benchmark" and named["settings"]["crop"] == "none"
    # The same maps under the paper's protocol (its own crop and range), as from the maps themselves.
    paper = _evaluate(split, "--gt-depths", str(out), "--protocol", "semidepth")
    maps_direct = _evaluate(
        split, "--annotated", ANNOT, "--protocol", "semidepth"
    )  # predictions need no image: no raw root
    with_raw = _evaluate(split, "--raw", RAW, "--annotated", ANNOT, "--protocol", "semidepth")
    assert paper["protocol"]["name"] == "semidepth"
    assert (
        [r["sparse"] for r in paper["per_image"]]
        == [r["sparse"] for r in maps_direct["per_image"]]
        == [r["sparse"] for r in with_raw["per_image"]]
    )
    # A choice made one by one on such a file starts from the protocol it was exported for.
    cropped = _evaluate(split, "--gt-depths", str(out), "--crop", "garg")
    assert cropped["protocol"]["name"] == "custom" and cropped["settings"]["truth_range"] == "positive"


def test_a_line_without_truth_writes_nothing(tmp_path, capsys):
    split = _split(tmp_path / "split.txt", [f"{D1} 5 l", f"{D9} 3 l", f"{D9} 4 l"])
    out = tmp_path / "gt.npz"
    assert (
        _export("--protocol", "semidepth", "--raw", RAW, "--annotated", ANNOT, "--split", str(split), "--out", str(out))
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("semidepth export-gt: error: ")
    assert f"2 of its 3 lines have no annotated maps to export (the first: {D9} 3 l, " in err[0]
    assert not out.exists() and list(tmp_path.iterdir()) == [split]
    assert _export("--protocol", "semidepth", "--raw", RAW, "--split", str(split), "--out", str(out)) == 2
    assert "give --annotated" in capsys.readouterr().err
