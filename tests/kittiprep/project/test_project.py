"""kittiprep project: exactness, deskew, resumption and every bad-input branch."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kitbase.atomic import temporary_path
from kitbase.errors import KittiFormatError
from kitbase.run_lock import run_lock
from kittiprep.calibration import invert_rigid, load_calibration
from kittiprep.cli import main
from kittiprep.geometry.deskew import deskew_points
from kittiprep.geometry.projection import project_scan
from kittiprep.io.images import is_complete_depth_png, read_depth_npz, read_depth_png
from kittiprep.io.layout import DrivePaths, depth_map_path, depth_maps
from kittiprep.io.oxts import read_oxts
from kittiprep.io.timestamps import read_timestamps
from kittiprep.io.velodyne import read_scan
from kittiprep.lidar_maps import ProjectionSpec, project_frame, sweep_motion
from kittiprep.project.config import ProjectConfig
from kittiprep.project.run import LOCK_NAME, run_projection
from kittiprep.synth.world import builtin_calibration
from kittiprep.testing import replicate_drive


def reference_projection(scan: np.ndarray, P: np.ndarray, width: int, height: int) -> np.ndarray:
    """Independent, simple projection: homogeneous product, one point at a time."""
    h = np.hstack([scan[:, :3].astype(np.float64), np.ones((len(scan), 1))]) @ P.T
    depth = np.zeros((height, width), np.float32)
    for x, y, z in h:
        if z <= 0.1:
            continue
        col, row = int(np.rint(x / z)), int(np.rint(y / z))
        if 0 <= col < width and 0 <= row < height and (depth[row, col] == 0 or z < depth[row, col]):
            depth[row, col] = z
    return depth


def test_exact_agreement_on_the_real_frame(kitti_sample):
    date = kitti_sample / "raw/2011_09_26"
    calib = load_calibration(date)
    scan = read_scan(date / "2011_09_26_drive_0001_sync/velodyne_points/data/0000000005.bin")
    maps = project_scan(scan, calib, (2, 3))
    for cam in (2, 3):
        ref = reference_projection(scan, calib.P_velo_to_image(cam), 1242, 375)
        np.testing.assert_array_equal(maps[cam], ref)
        assert 18_000 < np.count_nonzero(ref) < 21_000


def test_deskewed_real_frame_reproduces_the_official_map(kitti_sample):
    """The measurement behind bench/results/projection.md's figure (about 89% of the official pixels reproduced)."""
    drive = DrivePaths(kitti_sample / "raw/2011_09_26/2011_09_26_drive_0001_sync")
    calib = load_calibration(drive.date_dir)
    scan = read_scan(drive.scan(5))
    t = {w: read_timestamps(drive.timestamps("velodyne_points", w))[5] for w in ("start", "", "end")}
    motion = sweep_motion(read_oxts(drive.oxts(5)), t["start"], t["end"], t[""])
    figures = {}
    for deskew in (False, True):
        maps = project_frame(scan, calib, (2, 3), motion if deskew else None)
        official = read_depth_png(
            kitti_sample
            / "data_depth_velodyne/train/2011_09_26_drive_0001_sync/proj_depth/velodyne_raw/image_02/0000000005.png"
        )
        ours = maps[2]
        same = (ours > 0) & (official > 0) & (np.abs(ours - official) <= 1 / 256 + 1e-6)
        figures[deskew] = (same.sum() / np.count_nonzero(official), same.sum() / np.count_nonzero(ours))
    assert figures[False][0] < 0.05  # plain projection: depths differ by centimetres
    assert figures[True][0] > 0.80 and figures[True][1] > 0.80


def test_nearest_point_wins_in_project_scan():
    calib = builtin_calibration()
    T = invert_rigid(calib.T_cam_velo(2))
    K = calib.K_cam2

    def point(col, row, z):
        cam = np.array([(col - K[0, 2]) * z / K[0, 0], (row - K[1, 2]) * z / K[1, 1], z, 1.0])
        return (T @ cam)[:3]

    pts = np.array([point(600, 200, 20.0), point(600.3, 199.8, 7.0), point(600.4, 200.4, 12.0), point(601, 200, 30.0)])
    depth = project_scan(np.hstack([pts, np.zeros((4, 1))]), calib, (2,))[2]
    assert depth[200, 600] == pytest.approx(7.0, abs=1e-4)
    assert depth[200, 601] == pytest.approx(30.0, abs=1e-4)
    assert np.count_nonzero(depth) == 2


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([2, 3]))
def test_points_from_a_depth_map_land_back(seed, cam):
    rng = np.random.default_rng(seed)
    calib = builtin_calibration()
    K = calib.K(cam)
    truth = np.zeros((375, 1242), np.float32)
    rows, cols = rng.integers(0, 375, 300), rng.integers(0, 1242, 300)
    truth[rows, cols] = rng.uniform(1.0, 80.0, 300)
    r, c = np.nonzero(truth)
    z = truth[r, c].astype(np.float64)
    cam_pts = np.stack([(c - K[0, 2]) * z / K[0, 0], (r - K[1, 2]) * z / K[1, 1], z, np.ones_like(z)], 1)
    velo = cam_pts @ invert_rigid(calib.T_cam_velo(cam)).T
    depth = project_scan(velo, calib, (cam,))[cam]
    assert np.array_equal(depth > 0, truth > 0)
    np.testing.assert_allclose(depth, truth, atol=1e-4)


def test_deskew_recovers_the_unskewed_synthetic_scan(synth_drive):
    cfg, _ = synth_drive
    drive = DrivePaths(cfg.out / "raw" / cfg.date / cfg.drive_name)
    frame = 4
    scan = read_scan(drive.scan(frame))
    t = {w: read_timestamps(drive.timestamps("velodyne_points", w))[frame] for w in ("start", "", "end")}
    motion = sweep_motion(read_oxts(drive.oxts(frame)), t["start"], t["end"], t[""])
    truth = np.load(cfg.out / "truth" / cfg.drive_name / "lidar" / f"{frame:010d}.npz")["deskewed"]
    fixed = deskew_points(
        scan, motion.t_start, motion.t_end, motion.t_ref, np.asarray(motion.velocity), motion.yaw_rate
    )
    err = np.linalg.norm(fixed[:, :3] - truth, axis=1)
    raw_err = np.linalg.norm(scan[:, :3] - truth, axis=1)
    assert np.median(raw_err) > 0.1  # the skew is tens of centimetres
    assert np.median(err) < 0.01 and np.percentile(err, 99) < 0.03


@pytest.fixture()
def long_drive(synth_drive, tmp_path):
    cfg, _ = synth_drive
    src = DrivePaths(cfg.out / "raw" / cfg.date / cfg.drive_name)
    return replicate_drive(src, tmp_path / "raw", 40)


def test_run_writes_kitti_layout_and_resumes(long_drive, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    cfg = ProjectConfig(drive=long_drive.root, out=out, jobs=2)
    summary = run_projection(cfg, progress=False)
    assert summary.done == 40 and summary.deskew and not summary.bad
    assert 15_000 < summary.filled_per_camera[2] < 22_000
    first = depth_map_path(out, long_drive.name, "velodyne_raw", 3, 0)
    assert first == out / long_drive.name / "proj_depth" / "velodyne_raw" / "image_03" / "0000000000.png"
    assert is_complete_depth_png(first, (1242, 375))
    again = run_projection(cfg, progress=False)
    assert again.done == 0 and again.skipped == 40
    # A truncated output is not "valid": it is redone.
    first.write_bytes(first.read_bytes()[:1000])
    assert run_projection(cfg, progress=False).done == 1
    assert "40 projected" in summary.render() and "pixels filled per frame" in summary.render()


def test_npz_format_and_no_deskew(long_drive, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    cfg = ProjectConfig(
        drive=long_drive.root, out=out, cams=(2,), projection=ProjectionSpec(deskew=False), format="npz", jobs=1
    )
    summary = run_projection(cfg, progress=False)
    assert summary.done == 40 and not summary.deskew
    depth = read_depth_npz(depth_maps(out, long_drive.name, "velodyne_raw").path(2, 3, "npz"), (1242, 375))
    assert depth.dtype == np.float32 and np.count_nonzero(depth) > 10_000
    assert not depth_maps(out, long_drive.name, "velodyne_raw").path(3, 3, "npz").exists()


def _outputs(out):
    return {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


def test_killed_run_resumes_to_identical_outputs(synth_drive, tmp_path):
    cfg, _ = synth_drive
    src = DrivePaths(cfg.out / "raw" / cfg.date / cfg.drive_name)
    drive = replicate_drive(src, tmp_path / "raw", 400)
    ref_out, out = tmp_path / "ref", tmp_path / "killed"
    ref_out.mkdir()
    out.mkdir()
    run_projection(ProjectConfig(drive=drive.root, out=ref_out, jobs=1), progress=False)
    cmd = [
        sys.executable,
        "-m",
        "kittiprep.cli",
        "project",
        "--drive",
        str(drive.root),
        "--out",
        str(out),
        "--jobs",
        "1",
        "--quiet",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    folder = out / drive.name / "proj_depth" / "velodyne_raw" / "image_02"
    deadline = time.time() + 60
    while time.time() < deadline and (not folder.is_dir() or len(list(folder.glob("*.png"))) < 40):
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    written = len(list(folder.glob("*.png")))
    assert 40 <= written < 400, "the run was not killed mid-way"
    summary = run_projection(ProjectConfig(drive=drive.root, out=out, jobs=2), progress=False)
    assert summary.skipped >= written - 2 and summary.done + summary.skipped == 400
    assert _outputs(out) == _outputs(ref_out)


# --- bad input ---------------------------------------------------------------------


def _break(drive: DrivePaths, frame: int, data: bytes | None) -> None:
    path = drive.scan(frame)
    path.unlink()
    if data is not None:
        path.write_bytes(data)


@pytest.mark.parametrize(
    "damage, fragment",
    [
        (lambda d: _break(d, 7, b"\0" * 33), "not a multiple of 16"),
        (lambda d: _break(d, 7, b""), "empty or not a multiple of 16"),
        (lambda d: _break(d, 7, np.array([[1, 2, np.nan, 0]], np.float32).tobytes()), "NaN or inf"),
        (lambda d: _break(d, 7, np.array([[1, 2, np.inf, 0]], np.float32).tobytes()), "NaN or inf"),
        (
            lambda d: (d.date_dir / "calib_velo_to_cam.txt").unlink(),
            "calib_velo_to_cam.txt: calibration file is missing",
        ),
    ],
)
def test_bad_input_stops_with_file_and_reason(long_drive, tmp_path, damage, fragment):
    damage(long_drive)
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(KittiFormatError) as err:
        run_projection(ProjectConfig(drive=long_drive.root, out=out, jobs=1), progress=False)
    assert fragment in str(err.value)
    assert str(long_drive.root) in str(err.value) or str(long_drive.date_dir) in str(err.value)
    assert not list(out.rglob("*.tmp*")), "half-written files left behind"


def test_skip_bad_records_and_goes_on(long_drive, tmp_path):
    _break(long_drive, 7, np.array([[1, 2, np.nan, 0]], np.float32).tobytes())
    out = tmp_path / "out"
    out.mkdir()
    summary = run_projection(ProjectConfig(drive=long_drive.root, out=out, jobs=2, skip_bad=True), progress=False)
    assert summary.done == 39 and len(summary.bad) == 1 and "0000000007.bin" in summary.bad[0]
    assert not depth_map_path(out, long_drive.name, "velodyne_raw", 2, 7).exists()
    assert "bad: " in summary.render()


def test_not_a_drive_folder_and_cli_errors(tmp_path, capsys):
    (tmp_path / "out").mkdir()
    assert main(["project", "--drive", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert "not a drive folder" in capsys.readouterr().err
    assert main(["project", "--drive", str(tmp_path / "nope_sync"), "--out", str(tmp_path)]) == 2
    assert "drive folder does not exist" in capsys.readouterr().err
    with pytest.raises(ValueError, match="cams: expected distinct camera indices"):
        ProjectConfig(drive=tmp_path, out=tmp_path, cams=(2, 7))


def test_missing_output_folder_is_created(long_drive, tmp_path):
    out = tmp_path / "missing" / "deeper"
    summary = run_projection(ProjectConfig(drive=long_drive.root, out=out, cams=(2,), jobs=1), progress=False)
    assert (
        summary.done == len(long_drive.frames())
        and depth_map_path(out, long_drive.name, "velodyne_raw", 2, 0).is_file()
    )


# --- --skip-bad, one run per output, temporaries -------------------------------------


def test_skip_bad_skips_what_the_pre_check_finds(long_drive, tmp_path, capsys):
    _break(long_drive, 3, b"")  # empty scan
    _break(long_drive, 7, b"\0" * 33)  # truncated scan
    long_drive.image(3, 9).unlink()  # missing image: a gap, skipped with or without --skip-bad
    long_drive.oxts(11).unlink()  # missing OXTS packet: a gap too
    out = tmp_path / "out"
    summary = run_projection(ProjectConfig(drive=long_drive.root, out=out, jobs=1, skip_bad=True), progress=False)
    assert summary.frames == 40 and summary.done == 36 and len(summary.bad) == 2
    for fragment in ("0000000003.bin", "0000000007.bin"):
        assert any(fragment in b for b in summary.bad), fragment
    assert summary.missing == {9: "no image_03", 11: "no OXTS packet"}
    meta = json.loads(depth_maps(out, long_drive.name, "velodyne_raw").meta.read_text())
    assert meta["bad_frames"] == summary.bad and meta["missing_frames"] == {"9": "no image_03", "11": "no OXTS packet"}
    assert not depth_map_path(out, long_drive.name, "velodyne_raw", 2, 9).exists()
    # Without --skip-bad: one line naming the first bad file, exit 2.
    assert main(["project", "--drive", str(long_drive.root), "--out", str(tmp_path / "strict"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(long_drive.scan(3)) in err


@pytest.fixture()
def short_drive(synth_drive, tmp_path):
    cfg, _ = synth_drive
    return replicate_drive(DrivePaths(cfg.out / "raw" / cfg.date / cfg.drive_name), tmp_path / "raw", 3)


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_second_run_on_the_same_output_is_refused(short_drive, tmp_path, capsys):
    out = tmp_path / "out"
    maps = depth_maps(out, short_drive.name, "velodyne_raw")
    maps.folder.mkdir(parents=True)
    with run_lock(maps.folder / LOCK_NAME, maps.folder):
        assert main(["project", "--drive", str(short_drive.root), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert (
        err.count("\n") == 1 and f"another run (pid {os.getpid()}, since " in err and f"is writing {maps.folder}" in err
    )
    assert not list(maps.folder.rglob("*.png"))
    # The lock a killed run left (its process is gone) is taken over, and released at the end.
    (maps.folder / LOCK_NAME).write_text(json.dumps({"pid": _dead_pid(), "since": time.time()}))
    cfg = ProjectConfig(drive=short_drive.root, out=out, cams=(2,), jobs=1)
    assert run_projection(cfg, progress=False).done == 3
    assert not (maps.folder / LOCK_NAME).exists()


def test_temporaries_carry_the_pid_and_only_dead_ones_are_removed(short_drive, tmp_path):
    out = tmp_path / "out"
    cam_dir = depth_maps(out, short_drive.name, "velodyne_raw").cam_dir(2)
    cam_dir.mkdir(parents=True)
    final = cam_dir / "0000000001.png"
    assert temporary_path(final).name == f".0000000001.png.{os.getpid()}.tmp"
    dead, live = temporary_path(final, _dead_pid()), temporary_path(final, os.getppid())  # another live process's
    dead.write_bytes(b"half")
    assert not list(cam_dir.glob("*.png"))
    live.write_bytes(b"another run's")
    run_projection(ProjectConfig(drive=short_drive.root, out=out, cams=(2,), jobs=1), progress=False)
    assert not dead.exists() and live.read_bytes() == b"another run's"
    assert sorted(p.name for p in cam_dir.iterdir()) == sorted([live.name, *(f"{k:010d}.png" for k in range(3))])
