"""The real KITTI frames of ../shared/kitti_real as a new user has them: frames 25 and 45 of
drive 0001 have no OXTS packet, and only --no-deskew keeps them."""

from pathlib import Path

import pytest

from kittiprep.raw_drive import NO_PACKET_HINT, open_drive, render_missing

REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "kitti_real"
DRIVE = REAL / "raw" / "2011_09_26" / "2011_09_26_drive_0001_sync"
pytestmark = pytest.mark.skipif(not DRIVE.is_dir(), reason="the real KITTI frames (../shared/kitti_real) are absent")


def test_no_deskew_keeps_the_frames_without_a_packet():
    inputs, deskew = open_drive(DRIVE, (2, 3), None)  # OXTS exists for frames 0-5: compensated
    assert deskew and inputs.frames == (0, 1, 2, 3, 4, 5)
    assert dict(inputs.missing) == {25: "no OXTS packet", 45: "no OXTS packet"}
    assert render_missing(inputs.missing) == f"no OXTS packet 2 ({NO_PACKET_HINT})"
    inputs, deskew = open_drive(DRIVE, (2, 3), False)
    assert not deskew and inputs.frames == (0, 1, 2, 3, 4, 5, 25, 45) and inputs.missing == ()


def test_inspect_says_what_keeps_them(capsys):
    from kittiprep.cli import main

    assert main(["inspect", str(REAL / "raw"), "--annotated", str(REAL / "data_depth_annotated")]) == 0
    out = capsys.readouterr().out
    assert "2 dates, 3 drives, 59 frames (scans 59, image_02 59, image_03 59)" in out
    assert "project                 57   not: no OXTS packet 2" in out  # drive 0016 has no OXTS: kept, uncompensated
    assert f"({NO_PACKET_HINT})" in out


@pytest.mark.parametrize("given, meant", [(REAL, REAL / "raw"), (DRIVE, REAL / "raw"), (DRIVE.parent, REAL / "raw")])
def test_inspect_at_the_wrong_folder_level_says_what_it_found_and_exits_2(given, meant, capsys):
    """The KITTI folder above raw/, a drive's folder, a date's: one line naming what is there, what
    was expected and the folder meant, exit 2 (not "0 dates, 0 drives" and 0)."""
    from kittiprep.cli import main

    assert main(["inspect", str(given)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    expected = "no drive folder found: expected RAW/<date>/<date>_drive_NNNN_sync/"
    assert captured.err.startswith(f"kittiprep inspect: error: {given}: {expected}")
    assert captured.err.rstrip().endswith(f"{meant}") and "it holds " in captured.err


def test_flags_made_without_deskew_name_the_flag_that_reads_them(tmp_path, capsys):
    from kittiprep.cli import main

    audit = tmp_path / "audit"
    assert (
        main(
            [
                "audit-occlusions",
                "--drive",
                str(DRIVE),
                "--annotated",
                str(REAL / "data_depth_annotated"),
                "--out",
                str(audit),
                "--no-deskew",
                "--figures",
                "0",
            ]
        )
        == 0
    )
    cache = [
        "cache",
        "--raw",
        str(REAL / "raw"),
        "--annotated",
        str(REAL / "data_depth_annotated"),
        "--drives",
        DRIVE.name,
        "--source",
        "audited",
        "--flags",
        str(audit),
        "--height",
        "64",
        "--width",
        "128",
    ]
    assert main([*cache, "--out", str(tmp_path / "a.h5")]) == 2
    assert "pass --no-deskew to read them" in capsys.readouterr().err
    assert not (tmp_path / "a.h5").exists()
    assert main([*cache, "--out", str(tmp_path / "b.h5"), "--no-deskew"]) == 0
    capsys.readouterr()
    assert main(["verify-cache", str(tmp_path / "b.h5")]) == 0
    assert "3 samples, OK" in capsys.readouterr().out  # frames 5, 25 and 45: two of them have no OXTS packet


def test_audit_scores_every_frame_without_compensation(tmp_path, capsys):
    """Both variants audited: frames 25 and 45 (no OXTS packet) are in the uncompensated rows, and
    those rows over frames 5, 25 and 45 give the Table-1 figure of raw LiDAR (Abs Rel 0.0100)."""
    import json

    from kittiprep.cli import main

    assert (
        main(
            [
                "audit-occlusions",
                "--drive",
                str(DRIVE),
                "--annotated",
                str(REAL / "data_depth_annotated"),
                "--out",
                str(tmp_path),
                "--figures",
                "0",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "frames [25, 45] have no OXTS packet: audited without motion compensation only" in out
    report = json.loads((tmp_path / DRIVE.name / "proj_depth" / "occlusion_flags" / "report.json").read_text())
    assert sorted({(e["frame"], e["deskew"]) for e in report["entries"]}) == [
        (5, False),
        (5, True),
        (25, False),
        (45, False),
    ]
    assert report["skipped_frames"] == {}
    row = next(line.split() for line in out.splitlines() if line.split()[:3] == ["2", "False", "3"])
    assert float(row[5]) == pytest.approx(0.0100, abs=5e-5)
    flags = tmp_path / DRIVE.name / "proj_depth" / "occlusion_flags" / "image_02"
    assert sorted(p.name for p in flags.iterdir()) == ["0000000005.png"]  # the flags are the compensated maps'


def test_a_cache_of_two_dates_scales_each_frame_s_intrinsics_and_bf_from_its_own_size(tmp_path):
    """Drive 0001 (2011_09_26, 1242 x 375) and drive 0016 (2011_09_30, 1226 x 370) in one cache:
    each frame is resized from its own size, and its K and bf follow its own calibration."""
    import h5py
    import numpy as np

    from kittiprep.calibration import load_calibration
    from kittiprep.cli import main

    split = tmp_path / "split.txt"
    split.write_text("2011_09_26/2011_09_26_drive_0001_sync 0 l\n2011_09_30/2011_09_30_drive_0016_sync 0 l\n")
    out = tmp_path / "two_dates.h5"
    argv = [
        "cache",
        "--raw",
        str(REAL / "raw"),
        "--split",
        str(split),
        "--source",
        "raw",
        "--no-deskew",
        "--height",
        "64",
        "--width",
        "128",
        "--jobs",
        "1",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    with h5py.File(out, "r") as h5:
        drives = [d.decode() for d in h5["frame_id/drive"][:]]
        sizes, K, bf = h5["original_size"][:], h5["K_left"][:], h5["bf"][:]
    assert drives == ["2011_09_26_drive_0001_sync", "2011_09_30_drive_0016_sync"]
    assert sizes.tolist() == [[375, 1242], [370, 1226]]
    for i, date in enumerate(("2011_09_26", "2011_09_30")):
        calib = load_calibration(REAL / "raw" / date)
        sx, sy = 128 / sizes[i, 1], 64 / sizes[i, 0]
        k = calib.K(2)
        np.testing.assert_allclose(K[i, 0, 0], k[0, 0] * sx, rtol=1e-12)
        np.testing.assert_allclose(K[i, 1, 1], k[1, 1] * sy, rtol=1e-12)
        np.testing.assert_allclose(bf[i], calib.baseline * k[0, 0] * sx, rtol=1e-12)
    assert abs(bf[0] / bf[1] - 1) > 1e-3  # the two days' cameras differ: bf is per frame, not per cache
