"""``kittiprep synth --date``: the rig of each of KITTI's five recording days, drives added to a root."""

from __future__ import annotations

import numpy as np
import pytest

from kittiprep.calibration import load_calibration
from kittiprep.cli import main
from kittiprep.io.images import read_rgb
from kittiprep.io.layout import SynthRoot, depth_subset
from kittiprep.io.timestamps import read_timestamps
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.drive import ensure_calibration
from kittiprep.synth.kitti_calib import DAYS, RECORDING_DATES, write_kitti_calibration
from kittiprep.synth.world import builtin_calibration

# KITTI's raw release (each day's calib_cam_to_cam.txt): rectified size and fx of each day.
PUBLISHED = {
    "2011_09_26": ((1242, 375), 721.5377),
    "2011_09_28": ((1224, 370), 707.0493),
    "2011_09_29": ((1238, 374), 718.3351),
    "2011_09_30": ((1226, 370), 707.0912),
    "2011_10_03": ((1241, 376), 718.856),
}


@pytest.mark.parametrize("date", RECORDING_DATES)
def test_each_day_written_and_read_back(date, tmp_path):
    write_kitti_calibration(tmp_path, date)
    read, builtin = load_calibration(tmp_path), builtin_calibration(date)
    size, fx = PUBLISHED[date]
    assert read.image_size == builtin.image_size == size
    assert read.focal_length == pytest.approx(fx, abs=1e-9)
    for cam in range(4):
        np.testing.assert_array_equal(read.P_rect[cam], builtin.P_rect[cam])
        np.testing.assert_array_equal(read.K(cam), read.K(2))  # the rectified cameras share K
    np.testing.assert_array_equal(read.T_cam0_velo, builtin.T_cam0_velo)
    # Every day's rig: colour cameras ~0.53 m apart, camera 2 ~6 cm left of camera 0, the
    # Velodyne ~27-33 cm behind camera 0 (z of T_cam0_velo's translation).
    assert 0.529 < read.baseline < 0.537
    assert read.t_rect(2)[0] == pytest.approx(0.06, abs=2e-3)
    assert -0.34 < read.T_cam0_velo[2, 3] < -0.26
    assert read.T_velo_imu is not None


def test_published_values_and_stand_ins():
    # Spot checks against the published files (P_rect_02's offsets, R_rect_00, velo_to_cam T).
    assert builtin_calibration("2011_09_30").P_rect[2][0, 3] == 4.688783e01
    assert builtin_calibration("2011_10_03").P_rect[3][1, 3] == 2.369057e00
    assert builtin_calibration("2011_09_28").R_rect_00[0, 0] == 9.999128e-01
    assert builtin_calibration("2011_09_29").T_cam0_velo[2, 3] == -2.670414e-01
    assert DAYS["2011_09_26"].stand_ins == ()
    assert "P_rect_03" in DAYS["2011_09_29"].stand_ins and "P_rect_03" not in DAYS["2011_09_30"].stand_ins
    assert all("K_00" in DAYS[d].stand_ins for d in RECORDING_DATES[1:])


def test_config_dates_and_subsets(tmp_path):
    assert SynthConfig(out=tmp_path).date == "2011_09_26"
    with pytest.raises(ValueError, match="one of KITTI's recording days 2011_09_26, 2011_09_28"):
        SynthConfig(out=tmp_path, date="2011_09_27")
    assert SynthConfig(out=tmp_path).subset == "train"
    assert SynthConfig(out=tmp_path, drive="0002").subset == depth_subset("2011_09_26_drive_0002_sync") == "val"
    assert SynthConfig(out=tmp_path, date="2011_10_03", drive="0027").subset == "train"
    with pytest.raises(ValueError, match="subset"):
        SynthConfig(out=tmp_path, subset="test")
    with pytest.raises(ValueError, match="map_window"):
        SynthConfig(out=tmp_path, map_window=6)


def test_another_days_calibration_is_refused(tmp_path):
    write_kitti_calibration(tmp_path / "2011_09_28", "2011_09_26")
    with pytest.raises(ValueError, match="not the 2011_09_28 calibration.*1242x375, fx 721.538"):
        ensure_calibration(tmp_path / "2011_09_28", "2011_09_28")
    write_kitti_calibration(tmp_path / "2011_09_30", "2011_09_30")
    before = (tmp_path / "2011_09_30" / "calib_cam_to_cam.txt").stat().st_mtime_ns
    ensure_calibration(tmp_path / "2011_09_30", "2011_09_30")  # the same day's: kept as it is
    assert (tmp_path / "2011_09_30" / "calib_cam_to_cam.txt").stat().st_mtime_ns == before


def test_cli_adds_a_drive_of_another_day_to_a_root(tmp_path, capsys):
    root = SynthRoot(tmp_path)
    ensure_calibration(root.date_dir("2011_09_26"), "2011_09_26")
    other = root.drive("2011_09_26", "2011_09_26_drive_0001_sync").scan(0)
    other.parent.mkdir(parents=True)
    other.write_bytes(b"\0" * 16)
    args = [
        "synth",
        "--out",
        str(tmp_path),
        "--date",
        "2011_09_28",
        "--drive",
        "0002",
        "--frames",
        "1",
        "--first-frame",
        "24",
        "--map-window",
        "0",
        "--jobs",
        "1",
        "--quiet",
    ]
    assert main(args) == 0
    assert "1224x370 (2011_09_28)" in capsys.readouterr().out
    paths = root.drive("2011_09_28", "2011_09_28_drive_0002_sync")
    assert paths.frames() == [24] and read_rgb(paths.image(2, 24)).shape == (370, 1224, 3)
    assert len(read_timestamps(paths.timestamps("velodyne_points"))) == 25  # a line per index from 0
    assert load_calibration(paths.date_dir).image_size == (1224, 370)
    assert load_calibration(root.date_dir("2011_09_26")).image_size == (1242, 375)
    assert other.read_bytes() == b"\0" * 16  # the root's other drive is untouched
    # Single-scan map (window 0) in train/, where the depth release files this drive.
    assert root.annotated_maps("2011_09_28_drive_0002_sync", "train").path(2, 24).is_file()
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "2011_09_28_drive_0002_sync: drive already exists (use --overwrite" in err[0]
