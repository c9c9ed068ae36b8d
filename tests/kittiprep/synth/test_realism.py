"""What makes the synthetic world KITTI-like: moving vehicles, the stereo check and the
consistency check of the annotated maps (unit cases by hand, then on the drive)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from kittiprep.io.images import read_depth_png
from kittiprep.io.layout import OCCLUDED, depth_map_path
from kittiprep.synth.annotate import annotated_depth
from kittiprep.synth.scene import RoadPath
from kittiprep.synth.stereo import WINDOW, matchable
from kittiprep.synth.traffic import LEADING, ONCOMING, Traffic, Vehicle, place_vehicles
from kittiprep.synth.trajectory import make_trajectory
from kittiprep.synth.world import World

K = np.array([[100.0, 0.0, 32.0], [0.0, 100.0, 16.0], [0.0, 0.0, 1.0]])


def _straight_path() -> RoadPath:
    traj = make_trajectory(np.random.default_rng(0), -5.0, 15.0)
    n = traj.t.size
    flat = dict(
        x=10.0 * (traj.t - traj.t[0]),
        y=np.zeros(n),
        yaw=np.zeros(n),
        speed=np.full(n, 10.0),
        yaw_rate=np.zeros(n),
        accel=np.zeros(n),
    )
    return RoadPath(type(traj)(t=traj.t, **flat))


def test_vehicle_motion_along_the_road():
    path = _straight_path()  # ego: 10 m/s east, at x = 50 m at t = 0
    oncoming = Vehicle(ONCOMING, 4.0, 4.0, 1.8, (1.0, 0.0, 0.0), s0=100.0, speed=12.0)
    leading = Vehicle(LEADING, 0.0, 4.0, 1.8, (1.0, 0.0, 0.0), gap=20.0, gap_amp=5.0, gap_period=20.0, gap_phase=0.0)
    traffic = Traffic((oncoming, leading), path)
    T = traffic.poses(0, np.array([0.0, 1.0]))
    np.testing.assert_allclose(T[:, :3, 3], [[100.0, 4.0, 0.0], [88.0, 4.0, 0.0]], atol=1e-6)
    np.testing.assert_allclose(T[0, :2, 0], [-1.0, 0.0], atol=1e-9)  # faces west, towards the ego car
    T = traffic.poses(1, np.array([0.0, 5.0]))  # gap 20 + 5 sin(2 pi t / 20)
    np.testing.assert_allclose(T[:, 0, 3], [50.0 + 20.0, 100.0 + 25.0], atol=1e-6)


def test_rays_hit_a_vehicle_where_it_is_at_their_time():
    path = _straight_path()
    car = Vehicle(ONCOMING, 0.0, 4.0, 1.8, (1.0, 0.0, 0.0), s0=100.0, speed=10.0)
    traffic = Traffic((car,), path)
    origins = np.array([[50.0, 0.0, 0.6]] * 3)
    dirs = np.array([[1.0, 0.0, 0.0]] * 3)
    hits = traffic.cast(origins, dirs, np.array([0.0, 0.5, 1.0]))
    # The car's rear (now facing the ego car) is its front: 2 m ahead of its centre.
    np.testing.assert_allclose(hits.t, [48.0, 43.0, 38.0], atol=1e-4)
    np.testing.assert_array_equal(hits.vehicle, [0, 0, 0])
    np.testing.assert_allclose(hits.local[:, 0], 2.0, atol=1e-4)  # the same point of the car each time
    np.testing.assert_allclose(hits.normal, [[-1.0, 0.0, 0.0]] * 3, atol=1e-5)
    assert not np.isfinite(traffic.cast(origins[0], np.array([[0.0, 1.0, 0.0]]), 0.0).t[0])  # a ray beside it


def test_placement_is_seeded_and_keeps_clear_of_the_ego_car():
    path = _straight_path()
    a = place_vehicles(path, -1.0, 4.0, np.random.default_rng(7))
    b = place_vehicles(path, -1.0, 4.0, np.random.default_rng(7))
    assert a == b and any(v.kind == ONCOMING for v in a)
    assert len({v.speed for v in a if v.kind == ONCOMING}) == 1  # one flow: no car runs into another
    for v in a:
        if v.kind != ONCOMING:
            assert abs(v.gap) - v.gap_amp >= 8.0


def _textured(shape, rng):
    return cv2.GaussianBlur(rng.uniform(0, 255, shape).astype(np.float32), (0, 0), 1.0)


def test_matchable_by_hand():
    rng = np.random.default_rng(0)
    h, w, d = 40, 80, 6.0
    scene = _textured((h, w + 20), rng)
    left = np.clip(scene[:, 10 : 10 + w], 0, 255).astype(np.uint8)
    right = np.clip(scene[:, 10 + int(d) : 10 + int(d) + w], 0, 255).astype(np.uint8)  # right[u - d] = left[u]
    depth = np.full((h, w), 10.0, np.float32)
    fb = d * 10.0  # disparity 6 px at 10 m
    m = matchable(left, right, depth, depth, fb, -1)
    half = WINDOW // 2
    assert m[half:-half, half + int(d) : -half].all()
    assert not m[:, : int(d)].any()  # seen by the left camera only
    flat = left.copy()
    flat[:, 40:60] = 128  # textureless: nothing to match
    flat_r = right.copy()
    flat_r[:, 40 - int(d) : 60 - int(d)] = 128
    noisy = lambda im: np.clip(im + rng.normal(0, 1.5, im.shape), 0, 255).astype(np.uint8)  # noqa: E731
    assert not matchable(noisy(flat), noisy(flat_r), depth, depth, fb, -1)[10:30, 50].any()
    other = right.copy()
    other[:, 20:40] = np.clip(_textured((h, 20), rng), 0, 255).astype(np.uint8)  # a different view: a reflection
    assert not matchable(left, other, depth, depth, fb, -1)[10:30, 26 + half : 46 - half].any()
    near = depth.copy()
    near[:, 30:50] = 5.0  # the right camera sees a nearer surface there: occluded in it
    assert not matchable(left, right, depth, near, fb, -1)[10:30, 36 + 2 : 50].any()
    with pytest.raises(ValueError, match="direction"):
        matchable(left, right, depth, depth, fb, 0)


def test_annotation_drops_what_a_scan_saw_in_front_of_the_surface():
    h, w = 32, 64
    truth = np.full((h, w), 10.0, np.float32)
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    plane = np.stack([(u.ravel() - 32) / 100 * 10, (v.ravel() - 16) / 100 * 10, np.full(u.size, 10.0)], 1)
    ghost = plane[[5 * w + 20]] * 0.5  # something 5 m in front at pixel (row 5, col 20): a car no longer there
    behind = plane[[7 * w + 30]] * 1.5  # a point behind the surface: hidden, dropped alone
    annotated = annotated_depth(np.concatenate([plane, ghost, behind]), np.eye(4), K, truth)
    assert annotated[5, 20] == 0 and annotated[7, 30] == pytest.approx(10.0)
    assert np.count_nonzero(annotated) == h * w - 1
    mask = np.ones((h, w), bool)
    mask[:, :10] = False
    assert np.count_nonzero(annotated_depth(plane, np.eye(4), K, truth, mask)[:, :10]) == 0


@pytest.fixture(scope="module")
def movers(synth_drive):
    cfg, _ = synth_drive
    world = World(cfg.seed, cfg.frames)
    assert world.traffic.vehicles, "the test drive should have moving vehicles"
    return cfg, world


def test_moving_vehicles_are_skewed_in_the_scan_and_absent_from_the_annotation(movers):
    cfg, world = movers
    truth = cfg.out / "truth" / cfg.drive_name
    tl = world.timeline
    moving_points, counts = 0, [0, 0, 0, 0]  # annotated / all pixels, on moving cars and elsewhere
    for frame in (5, 6):
        lidar = np.load(truth / "lidar" / f"{frame:010d}.npz")
        vehicle, t, deskewed = lidar["vehicle"], lidar["time"] + tl.velo_mid[frame], lidar["deskewed"]
        T_world_velo = world.T_world_velo(np.array([tl.velo_mid[frame]]))[0]
        world_pts = deskewed @ T_world_velo[:3, :3].T + T_world_velo[:3, 3]  # perfectly ego-compensated
        for k in np.unique(vehicle[vehicle >= 0]):
            sel = np.nonzero(vehicle == k)[0]
            moving_points += sel.size
            v = world.traffic.vehicles[k]
            at_fire = np.einsum(
                "nji,nj->ni",
                world.traffic.poses(k, t[sel])[:, :3, :3],
                world_pts[sel] - world.traffic.poses(k, t[sel])[:, :3, 3],
            )
            assert np.all(np.abs(at_fire[:, 0]) < v.length / 2 + 0.1) and np.all(
                np.abs(at_fire[:, 1]) < v.width / 2 + 0.1
            )
            if v.kind == ONCOMING:  # at the exposure the car is elsewhere: the skew of its own motion
                T_exp = world.traffic.poses(k, np.array([tl.velo_mid[frame]]))[0]
                at_exp = (world_pts[sel] - T_exp[:3, 3]) @ T_exp[:3, :3]
                shift = np.abs(at_exp[:, 0] - at_fire[:, 0])
                np.testing.assert_allclose(shift, v.speed * np.abs(t[sel] - tl.velo_mid[frame]), atol=0.2)
        for cam in (2, 3):
            moving = np.load(truth / "moving" / f"image_0{cam}" / f"{frame:010d}.npz")["vehicle"] >= 0
            annotated = read_depth_png(
                depth_map_path(cfg.out / "data_depth_annotated" / "train", cfg.drive_name, "groundtruth", cam, frame)
            )
            lidar_rows = np.zeros_like(moving)
            lidar_rows[150:] = True  # where the LiDAR sees
            counts[0] += np.count_nonzero(annotated[moving & lidar_rows])
            counts[1] += np.count_nonzero(moving & lidar_rows)
            counts[2] += np.count_nonzero(annotated[~moving & lidar_rows])
            counts[3] += np.count_nonzero(~moving & lidar_rows)
    assert moving_points > 100 and counts[1] > 1000
    on_moving, on_static = counts[0] / counts[1], counts[2] / counts[3]
    # Only where the accumulated scans agree (a slow leading car, in part) does a moving car keep points.
    assert on_moving < 0.3 * on_static, (on_moving, on_static)


def test_truth_sees_the_vehicles_at_the_exposure(movers):
    cfg, world = movers
    truth = cfg.out / "truth" / cfg.drive_name
    saved = np.load(truth / "vehicles.npz")
    assert list(saved["kind"]) == [v.kind for v in world.traffic.vehicles]
    poses = np.loadtxt(truth / "poses_cam02.txt").reshape(-1, 3, 4)
    checked = 0
    for frame in range(cfg.frames):
        ids = np.load(truth / "moving" / "image_02" / f"{frame:010d}.npz")["vehicle"]
        depth = read_depth_png(truth / "depth" / "image_02" / f"{frame:010d}.png")
        for k in np.unique(ids[ids >= 0]):
            T_world_vehicle = saved["T_world_vehicle"][frame, k]
            R, p = poses[frame][:, :3], poses[frame][:, 3]
            z_centre = (R.T @ (T_world_vehicle[:3, 3] - p))[2]  # vehicle centre in camera 2 at the exposure
            half = saved["size"][k, 0] / 2
            if np.count_nonzero(ids == k) > 200:
                assert z_centre - half - 0.3 <= np.median(depth[ids == k]) <= z_centre + half, (frame, k)
                checked += 1
    assert checked > 0


def test_static_world_without_stereo_check_is_the_kind_one(tmp_path):
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.drive import generate

    cfg = SynthConfig(out=tmp_path, frames=11, seed=3, jobs=2, moving_vehicles=False, stereo_check=False)
    summary = generate(cfg, progress=False)
    assert summary["moving_vehicles"] == 0 and summary["moving_fraction"] == 0.0
    lidar = np.load(tmp_path / "truth" / cfg.drive_name / "lidar" / "0000000005.npz")
    assert np.all(lidar["vehicle"] == -1) and np.count_nonzero(lidar["visibility"] == OCCLUDED) > 0
    assert summary["annotated_density"] > 0.2  # every consistent point kept (with the stereo check: ~0.19)
