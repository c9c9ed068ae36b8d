import numpy as np
import pytest

from kitbase.errors import KittiFormatError
from kittiprep.calibration import invert_rigid, load_calibration
from kittiprep.synth.kitti_calib import write_kitti_calibration
from kittiprep.synth.world import builtin_calibration


def test_builtin_equals_written_and_read(tmp_path):
    write_kitti_calibration(tmp_path)
    read = load_calibration(tmp_path)
    builtin = builtin_calibration()
    np.testing.assert_array_equal(read.T_cam0_velo, builtin.T_cam0_velo)
    for cam in range(4):
        np.testing.assert_array_equal(read.P_rect[cam], builtin.P_rect[cam])
    assert read.image_size == (1242, 375)


def test_derived_geometry_is_consistent():
    calib = builtin_calibration()
    # Projection matrix and metric transform agree: P_velo = K @ [T_cam2_velo]_3x4.
    np.testing.assert_allclose(calib.P_velo_to_image(2), calib.K_cam2 @ calib.T_cam2_velo[:3], atol=1e-9)
    # The colour stereo baseline of KITTI is about 0.53 m; camera 3 is to the right of 2.
    assert calib.baseline == pytest.approx(0.5327, abs=1e-3)
    # Camera 2 sits ~6 cm left of camera 0 (x_cam = x_rect0 + t, so t_x > 0).
    assert calib.t_rect(2)[0] == pytest.approx(0.0599, abs=1e-3)
    np.testing.assert_allclose(invert_rigid(calib.T_cam2_velo) @ calib.T_cam2_velo, np.eye(4), atol=1e-12)
    assert calib.focal_length == pytest.approx(721.5377)


def test_frozen():
    calib = builtin_calibration()
    with pytest.raises(AttributeError):  # dataclasses.FrozenInstanceError
        calib.image_size = (1, 1)
    with pytest.raises(ValueError):
        calib.T_cam0_velo[0, 0] = 2.0


def test_missing_key_names_file_and_key(tmp_path):
    write_kitti_calibration(tmp_path)
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_text("".join(line + "\n" for line in path.read_text().splitlines() if not line.startswith("P_rect_03")))
    with pytest.raises(KittiFormatError) as err:
        load_calibration(tmp_path)
    assert str(path) in str(err.value) and "'P_rect_03'" in str(err.value)


def test_malformed_velo_value(tmp_path):
    write_kitti_calibration(tmp_path)
    path = tmp_path / "calib_velo_to_cam.txt"
    path.write_text(path.read_text().replace("T: -4.069766e-03", "T: -4.069766e-O3"))
    with pytest.raises(KittiFormatError, match=r"calib_velo_to_cam\.txt: key 'T'"):
        load_calibration(tmp_path)


def test_missing_calibration_file(tmp_path):
    with pytest.raises(KittiFormatError, match="calib_cam_to_cam.txt: calibration file is missing"):
        load_calibration(tmp_path)


def test_real_calibration_matches_pykitti(kitti_sample):
    pykitti = pytest.importorskip("pykitti")
    date_dir = kitti_sample / "raw" / "2011_09_26"
    ours = load_calibration(date_dir)
    theirs = pykitti.utils.read_calib_file(str(date_dir / "calib_cam_to_cam.txt"))
    np.testing.assert_allclose(ours.P_rect[2], theirs["P_rect_02"].reshape(3, 4))
    np.testing.assert_allclose(ours.R_rect_00[:3, :3], theirs["R_rect_00"].reshape(3, 3))
    assert ours.T_velo_imu is not None
    # pykitti keeps only the x part of the rectified camera offsets; ours keeps all of it.
    raw = pykitti.raw(str(kitti_sample / "raw"), "2011_09_26", "0001", frames=[5])
    np.testing.assert_allclose(ours.T_cam2_velo[:3, :3], raw.calib.T_cam2_velo[:3, :3], atol=1e-12)
    np.testing.assert_allclose(ours.T_cam2_velo[0, 3], raw.calib.T_cam2_velo[0, 3], atol=3e-3)
