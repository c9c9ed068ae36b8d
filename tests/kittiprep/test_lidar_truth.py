"""The raw-LiDAR truth (monodepth2's ``eigen`` depth): hand-made rig, and the real frame."""

from pathlib import Path

import numpy as np
import pytest

from kittiprep.calibration import Calibration, load_calibration
from kittiprep.geometry.lidar_truth import lidar_truth_map
from kittiprep.geometry.projection import project_scan
from kittiprep.io.velodyne import read_scan

SAMPLE = Path(__file__).resolve().parents[2] / ".." / "shared" / "kitti_sample" / "raw" / "2011_09_26"


def _rig() -> Calibration:
    """Velodyne (x ahead, y left, z up) 0.27 m behind camera 0; f = 100 px, 20 x 10 images, 0.5 m baseline."""
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    T[:3, 3] = [0.0, 0.0, -0.27]
    K = np.array([[100.0, 0, 10], [0, 100.0, 5], [0, 0, 1]])
    P = {c: np.hstack([K, np.zeros((3, 1))]) for c in (0, 1, 2)}
    P[3] = np.hstack([K, K @ np.array([[-0.5], [0], [0]])])
    return Calibration(T_cam0_velo=T, R_rect_00=np.eye(4), P_rect=P, image_size=(20, 10))


def test_depth_is_velodyne_x_nearest_point_wins():
    calib = _rig()
    # Two points on the optical axis (pixel (5, 10) of camera 2) and one behind the sensor.
    points = np.array([[20.0, 0, 0], [10.0, 0, 0], [-5.0, 0, 0]])
    x = lidar_truth_map(points, calib, 2)
    assert x[5, 10] == pytest.approx(10.0)
    assert np.count_nonzero(x) == 1
    z = lidar_truth_map(points, calib, 2, depth="camera_z")
    assert z[5, 10] == pytest.approx(9.73, abs=1e-5)
    # Camera 3, 0.5 m to the right: u = 10 - 50 / 9.73 = 4.861 -> column 5, u = 10 - 50 / 19.73 = 7.47 -> 7.
    x3 = lidar_truth_map(points, calib, 3)
    assert x3[5, 5] == pytest.approx(10.0) and x3[5, 7] == pytest.approx(20.0) and np.count_nonzero(x3) == 2


def test_exact_pixel_centre_not_one_pixel_off():
    calib = _rig()
    # y = -0.0973 m at 10 m: u = 10 + 100 * 0.0973 / 9.73 = 11.0 exactly -> column 11 (monodepth2's export: 10).
    x = lidar_truth_map(np.array([[10.0, -0.0973, 0.0]]), calib, 2)
    assert np.argwhere(x > 0).tolist() == [[5, 11]]


def test_bad_arguments():
    calib = _rig()
    with pytest.raises(ValueError, match="depth: expected one of"):
        lidar_truth_map(np.zeros((1, 3)), calib, 2, depth="range")
    with pytest.raises(ValueError, match="colour cameras"):
        lidar_truth_map(np.zeros((1, 3)), calib, 0)
    with pytest.raises(ValueError, match=r"expected \(N, >=3\)"):
        lidar_truth_map(np.zeros((4, 2)), calib, 2)


@pytest.mark.skipif(not SAMPLE.is_dir(), reason="the real KITTI sample (../shared/kitti_sample) is absent")
def test_real_frame_velodyne_x_is_camera_z_plus_the_offset():
    calib = load_calibration(SAMPLE)
    points = read_scan(SAMPLE / "2011_09_26_drive_0001_sync" / "velodyne_points" / "data" / "0000000005.bin")
    for cam in (2, 3):
        x = lidar_truth_map(points, calib, cam)
        z = lidar_truth_map(points, calib, cam, depth="camera_z")
        assert np.array_equal(z, project_scan(points, calib, (cam,))[cam])  # camera z is what `project` writes
        both = (x > 0) & (z > 0)
        assert both.sum() == (z > 0).sum() > 15000
        assert np.median(x[both] - z[both]) == pytest.approx(0.2865, abs=2e-3)
