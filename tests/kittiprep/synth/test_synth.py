"""The synthetic drive: KITTI format, realism figures, and the geometry of its truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kittiprep.calibration import load_calibration
from kittiprep.cli import main
from kittiprep.geometry.deskew import deskew_points
from kittiprep.geometry.projection import project_to_camera
from kittiprep.io.images import read_depth_png, read_rgb
from kittiprep.io.layout import OCCLUDED, VISIBLE, DrivePaths, depth_map_path
from kittiprep.io.oxts import read_oxts
from kittiprep.io.timestamps import read_timestamps
from kittiprep.io.velodyne import read_scan
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.drive import generate


def _paths(cfg):
    return DrivePaths.from_folder(cfg.out / "raw" / cfg.date / cfg.drive_name)


def test_layout_is_kitti(synth_drive):
    cfg, _ = synth_drive
    paths = _paths(cfg)
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt", "calib_imu_to_velo.txt"):
        assert (paths.date_dir / name).is_file()
    assert paths.frames() == list(range(cfg.frames))
    for sensor in ("image_00", "image_01", "image_02", "image_03", "oxts", "velodyne_points"):
        assert len(read_timestamps(paths.timestamps(sensor))) == cfg.frames
    for which in ("start", "end"):
        assert len(read_timestamps(paths.timestamps("velodyne_points", which))) == cfg.frames
    assert (paths.root / "oxts" / "dataformat.txt").read_text().startswith("lat:")
    assert read_rgb(paths.image(2, 0)).shape == (375, 1242, 3)
    import cv2

    gray = cv2.imread(str(paths.image(0, 0)), cv2.IMREAD_UNCHANGED)
    assert gray.dtype == np.uint8 and gray.shape == (375, 1242)


def test_pykitti_loads_it(synth_drive):
    pykitti = pytest.importorskip("pykitti")
    cfg, _ = synth_drive
    data = pykitti.raw(str(cfg.out / "raw"), cfg.date, cfg.drive)
    assert len(data.velo_files) == cfg.frames
    assert data.get_velo(cfg.frames - 1).shape[1] == 4
    left, right = data.get_rgb(3)
    assert left.size == (1242, 375) and right.size == (1242, 375)
    assert len(data.oxts) == cfg.frames
    # pykitti's Mercator poses reproduce the distance the car drove between frames.
    step = np.linalg.norm(data.oxts[6].T_w_imu[:3, 3] - data.oxts[5].T_w_imu[:3, 3])
    assert 0.4 < step < 1.6  # 5-15 m/s at ~10 Hz
    assert data.calib.b_rgb == pytest.approx(0.53, abs=0.01)


def test_sensor_realism(synth_drive):
    cfg, summary = synth_drive
    paths = _paths(cfg)
    scan = read_scan(paths.scan(4))
    assert 100_000 <= len(scan) <= 130_000
    r = np.linalg.norm(scan[:, :3], axis=1)
    elevation = np.degrees(np.arcsin(scan[:, 2] / r))
    assert elevation.max() < 2.3 and -25.3 < elevation.min() < -24.0
    assert 0.0 <= scan[:, 3].min() and scan[:, 3].max() <= 1.0
    start = read_timestamps(paths.timestamps("velodyne_points", "start"))
    end = read_timestamps(paths.timestamps("velodyne_points", "end"))
    np.testing.assert_allclose(end[:-1], start[1:], atol=1e-6)
    oxts = read_oxts(paths.oxts(4))
    assert 5.0 <= oxts.vf <= 15.0 and abs(oxts.wu) < 0.2
    assert summary["occluded_fraction"] > 0.002  # parallax occlusions exist


def test_annotated_maps(synth_drive):
    cfg, _ = synth_drive
    root = cfg.out / "data_depth_annotated" / "train"
    for frame in range(cfg.frames):
        exists = depth_map_path(root, cfg.drive_name, "groundtruth", 2, frame).exists()
        assert exists == (5 <= frame < cfg.frames - 5), frame
    for cam in (2, 3):
        depth = read_depth_png(depth_map_path(root, cfg.drive_name, "groundtruth", cam, 5), expected_size=(1242, 375))
        density = np.count_nonzero(depth) / depth.size
        assert 0.12 <= density <= 0.30, density  # real: 19.5% on drive 0001 frame 5
        assert np.count_nonzero(depth[:100]) == 0  # nothing above the LiDAR's view
        truth = read_depth_png(cfg.out / "truth" / cfg.drive_name / "depth" / f"image_0{cam}" / "0000000005.png")
        m = depth > 0
        rel = np.abs(depth[m] - truth[m]) / truth[m]
        # Tolerance 1% + 3 cm (was 0.5% + 2 cm): looser, as Uhrig et al.'s stereo check, so that
        # the density matches the real map's after the stereo and free-space checks drop their share.
        assert np.median(rel) < 0.005 and np.all(np.abs(depth[m] - truth[m]) <= 0.01 * truth[m] + 0.03 + 1 / 128)


def _deskewed_projection(cfg, frame, deskew=True):
    paths = _paths(cfg)
    calib = load_calibration(paths.date_dir)
    scan = read_scan(paths.scan(frame))
    if deskew:
        oxts = read_oxts(paths.oxts(frame))
        start = read_timestamps(paths.timestamps("velodyne_points", "start"))[frame]
        end = read_timestamps(paths.timestamps("velodyne_points", "end"))[frame]
        mid = read_timestamps(paths.timestamps("velodyne_points"))[frame]  # the exposure time
        scan = deskew_points(scan, start, end, mid, np.array([oxts.vf, oxts.vl, oxts.vu]), oxts.wu, calib.T_velo_imu)
    uv, z, keep = project_to_camera(scan, calib.P_velo_to_image(2))
    truth = read_depth_png(cfg.out / "truth" / cfg.drive_name / "depth" / "image_02" / f"{frame:010d}.png")
    vis = np.load(cfg.out / "truth" / cfg.drive_name / "lidar" / f"{frame:010d}.npz")["visibility"][:, 0][keep]
    col, row = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
    inside = (col >= 0) & (col < 1242) & (row >= 0) & (row < 375)
    t = np.zeros(len(z))
    t[inside] = truth[row[inside], col[inside]]
    return z, t, vis, inside


def test_deskewed_scan_agrees_with_true_depth(synth_drive):
    cfg, _ = synth_drive
    z, t, vis, inside = _deskewed_projection(cfg, 6)
    visible = inside & (vis == VISIBLE) & (t > 0)
    assert visible.sum() > 10_000
    rel = np.abs(z[visible] - t[visible]) / t[visible]
    assert np.median(rel) < 0.01
    # The raw (skewed) scan agrees clearly worse. The images are exposed at mid-sweep, when
    # the laser faces forward, so the skew inside the image is smaller than behind the car.
    z0, t0, vis0, inside0 = _deskewed_projection(cfg, 6, deskew=False)
    visible0 = inside0 & (vis0 == VISIBLE) & (t0 > 0)
    rel0 = np.abs(z0[visible0] - t0[visible0]) / t0[visible0]
    assert np.percentile(rel0, 99) > 1.4 * np.percentile(rel, 99)
    assert rel0.mean() > 1.4 * rel.mean()


def test_occluded_points_are_behind_the_visible_surface(synth_drive):
    cfg, _ = synth_drive
    z, t, vis, inside = _deskewed_projection(cfg, 6)
    occluded = inside & (vis == OCCLUDED) & (t > 0)
    assert occluded.sum() > 50
    assert np.mean(z[occluded] > t[occluded] * 1.02) > 0.9  # the rest sit on depth edges, within a pixel
    assert np.median(z[occluded] - t[occluded]) > 0.5


def test_truth_files(synth_drive):
    cfg, _ = synth_drive
    truth = cfg.out / "truth" / cfg.drive_name
    meta = json.loads((truth / "meta.json").read_text())
    assert meta["visibility_codes"] == {"outside": 0, "visible": 1, "occluded": 2}
    lidar = np.load(truth / "lidar" / "0000000003.npz")
    scan = read_scan(_paths(cfg).scan(3))
    assert lidar["visibility"].shape == (len(scan), 2) and lidar["deskewed"].shape == (len(scan), 3)
    assert np.abs(lidar["time"]).max() < 0.06  # within the sweep around its middle
    poses = np.loadtxt(truth / "poses_cam02.txt")
    assert poses.shape == (cfg.frames, 12)
    dense = read_depth_png(truth / "depth" / "image_03" / "0000000003.png")
    assert np.count_nonzero(dense) / dense.size > 0.8  # dense, apart from the sky


def test_deterministic_and_independent_of_jobs(tmp_path):
    a = SynthConfig(out=tmp_path / "a", frames=2, seed=5, jobs=1)
    b = SynthConfig(out=tmp_path / "b", frames=2, seed=5, jobs=2)
    generate(a, progress=False)
    generate(b, progress=False)
    files_a = sorted(p.relative_to(a.out) for p in a.out.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b.out) for p in b.out.rglob("*") if p.is_file())
    assert files_a == files_b and len(files_a) > 20
    for rel in files_a:
        assert (a.out / rel).read_bytes() == (b.out / rel).read_bytes(), rel


def test_without_gray_cameras_the_rest_is_the_same_bytes(tmp_path):
    a = SynthConfig(out=tmp_path / "a", frames=2, seed=5, jobs=1)
    b = SynthConfig(out=tmp_path / "b", frames=2, seed=5, jobs=1, gray_cameras=False)
    generate(a, progress=False)
    generate(b, progress=False)
    files_a = {p.relative_to(a.out) for p in a.out.rglob("*") if p.is_file()}
    files_b = {p.relative_to(b.out) for p in b.out.rglob("*") if p.is_file()}
    gray = {rel for rel in files_a if {"image_00", "image_01"} & set(rel.parts)}
    assert len(gray) == 2 * (2 + 1)  # two frames and a timestamps file per camera
    assert files_b == files_a - gray
    for rel in files_b:
        if rel.name == "meta.json":
            meta_a, meta_b = json.loads((a.out / rel).read_text()), json.loads((b.out / rel).read_text())
            assert (meta_a.pop("cameras"), meta_b.pop("cameras")) == ([0, 1, 2, 3], [2, 3])
            assert meta_a == meta_b
        else:
            assert (a.out / rel).read_bytes() == (b.out / rel).read_bytes(), rel
    assert (
        main(
            [
                "synth",
                "--out",
                str(tmp_path / "c"),
                "--frames",
                "2",
                "--seed",
                "5",
                "--jobs",
                "1",
                "--no-gray-cameras",
                "--quiet",
            ]
        )
        == 0
    )
    assert not list((tmp_path / "c").rglob("image_00"))


def test_cli_bad_arguments(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path), "--drive", "12", "--frames", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "drive: expected four digits" in err
    with pytest.raises(SystemExit):
        main(["synth", "--out", str(tmp_path), "--frames", "0"])


def test_cli_refuses_to_overwrite(synth_drive, capsys):
    cfg, _ = synth_drive
    assert main(["synth", "--out", str(cfg.out), "--frames", "2", "--seed", "3"]) == 2
    assert "already exists (use --overwrite" in capsys.readouterr().err
