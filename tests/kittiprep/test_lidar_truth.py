"""The raw-LiDAR truth (monodepth2's ``eigen`` depth): hand-made rig, and the real frame; monodepth2's
exported map, against a point-by-point statement of its rule."""

from collections import Counter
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
    with pytest.raises(ValueError, match="pixels: expected one of"):
        lidar_truth_map(np.zeros((1, 3)), calib, 2, pixels="corners")


def _monodepth2_by_point(points: np.ndarray, calib: Calibration, cam: int, P: np.ndarray | None = None) -> np.ndarray:
    """monodepth2's export rule, one point at a time: the points ahead of the sensor projected
    with no camera-z test, pixel (round(u) - 1, round(v) - 1), each pixel its last point's x;
    then each index of row * (W - 1) + col - 1 shared by several points writes their smallest
    x to the pixel of the first of them."""
    width, height = calib.image_size
    P = calib.P_velo_to_image(cam) if P is None else P
    kept = []
    for x, y, z in points[:, :3].astype(np.float64):
        if x < 0:
            continue
        h = P @ np.array([x, y, z, 1.0])
        with np.errstate(divide="ignore", invalid="ignore"):
            col, row = np.round(h[0] / h[2]) - 1, np.round(h[1] / h[2]) - 1
        if 0 <= col < width and 0 <= row < height:
            kept.append((int(row), int(col), x))
    depth = np.zeros((height, width))
    for row, col, x in kept:
        depth[row, col] = x
    index = [row * (width - 1) + col - 1 for row, col, _ in kept]
    for shared, count in Counter(index).items():
        if count > 1:
            members = [k for k, i in enumerate(index) if i == shared]
            row, col, _ = kept[members[0]]
            depth[row, col] = min(kept[k][2] for k in members)
    return depth.astype(np.float32)


def test_monodepth2_pixels_one_up_left_and_its_last_point():
    calib = _rig()  # 20 x 10, principal point (10, 5), f = 100 px, camera 0 0.27 m ahead of the Velodyne
    on_axis = np.array([[20.27, 0, 0], [10.27, 0, 0]])  # pixel (5, 10), monodepth2's (4, 9)
    x = lidar_truth_map(on_axis, calib, 2, pixels="monodepth2")
    assert np.argwhere(x > 0).tolist() == [[4, 9]] and x[4, 9] == pytest.approx(10.27)  # the nearer
    # Many points on few pixels, some behind the sensor, some between the two sensors' planes.
    rng = np.random.default_rng(3)
    cloud = np.column_stack([rng.uniform(-1.0, 8.0, 400), rng.uniform(-0.6, 0.6, 400), rng.uniform(-0.3, 0.3, 400)])
    np.testing.assert_array_equal(
        lidar_truth_map(cloud, calib, 2, pixels="monodepth2"), _monodepth2_by_point(cloud, calib, 2)
    )
    np.testing.assert_array_equal(
        lidar_truth_map(cloud, calib, 3, pixels="monodepth2"), _monodepth2_by_point(cloud, calib, 3)
    )


def test_monodepth2_edge_merge_by_hand():
    calib = _rig()
    width = calib.image_size[0]

    # Pixel (row 4, col 0) and (row 3, col 19) have one sub2ind index: 4 * 19 - 1 = 3 * 19 + 18 = 75.
    # monodepth2's pixel (r, c) is round(v) - 1, round(u) - 1: aim at u = c + 1, v = r + 1 with x - 0.27 = 10.
    def at(row, col, x):
        d = x - 0.27
        return [x, -(col + 1 - 10) * d / 100, -(row + 1 - 5) * d / 100]

    first, second = at(4, 0, 30.27), at(3, width - 1, 12.27)
    x = lidar_truth_map(np.array([first, second]), calib, 2, pixels="monodepth2")
    # The pair's smallest depth goes to the first point's pixel; the second pixel keeps its own point.
    assert x[4, 0] == pytest.approx(12.27) and x[3, width - 1] == pytest.approx(12.27)
    x = lidar_truth_map(np.array([second, first]), calib, 2, pixels="monodepth2")
    assert x[3, width - 1] == pytest.approx(12.27) and x[4, 0] == pytest.approx(30.27)
    np.testing.assert_array_equal(x, _monodepth2_by_point(np.array([second, first]), calib, 2))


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


@pytest.mark.skipif(not SAMPLE.is_dir(), reason="the real KITTI sample (../shared/kitti_sample) is absent")
def test_real_frame_monodepth2_map_is_its_rule_and_the_centres_map_shifted():
    calib = load_calibration(SAMPLE)
    points = read_scan(SAMPLE / "2011_09_26_drive_0001_sync" / "velodyne_points" / "data" / "0000000005.bin")
    pykitti = pytest.importorskip("pykitti")
    cam_to_cam = pykitti.utils.read_calib_file(str(SAMPLE / "calib_cam_to_cam.txt"))
    velo_to_cam = pykitti.utils.read_calib_file(str(SAMPLE / "calib_velo_to_cam.txt"))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = velo_to_cam["R"].reshape(3, 3), velo_to_cam["T"]
    R = np.eye(4)
    R[:3, :3] = cam_to_cam["R_rect_00"].reshape(3, 3)
    for cam in (2, 3):
        P = cam_to_cam[f"P_rect_0{cam}"].reshape(3, 4) @ R @ T  # read from the files here, not by the code under test
        got = lidar_truth_map(points, calib, cam, pixels="monodepth2")
        np.testing.assert_array_equal(got, _monodepth2_by_point(points, calib, cam, P))
        centres = lidar_truth_map(points, calib, cam)
        both = (got[:-1, :-1] > 0) & (centres[1:, 1:] > 0)
        # One pixel up and left of the centres' map, the same depth almost everywhere (edges and ties apart).
        assert both.sum() > 15000 and np.mean(got[:-1, :-1][both] == centres[1:, 1:][both]) > 0.999
