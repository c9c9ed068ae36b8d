import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from kittiprep.geometry.deskew import deskew_points, firing_fraction, planar_motion
from kittiprep.synth.world import builtin_calibration


def test_firing_fraction_follows_kitti_rotation():
    # Starts behind the car, turns clockwise seen from above: left 0.25, front 0.5, right 0.75.
    pts = np.array([[0.0, 5.0, 0], [5.0, 0.0, 0], [0.0, -5.0, 0], [-5.0, 1e-9, 0], [-5.0, -1e-9, 0]])
    np.testing.assert_allclose(firing_fraction(pts), [0.25, 0.5, 0.75, 0.0, 1.0], atol=1e-9)


def test_planar_motion_straight_and_circle():
    R, t = planar_motion(np.array([0.5]), np.array([10.0, 0, 0]), 0.0)
    np.testing.assert_allclose(t[0], [5.0, 0, 0])
    np.testing.assert_allclose(R[0], np.eye(3))
    # Quarter circle of radius v/w: ends at (r, r) facing +y.
    v, w = 2.0, np.pi / 2
    R, t = planar_motion(np.array([1.0]), np.array([v, 0, 0]), w)
    r = v / w
    np.testing.assert_allclose(t[0], [r, r, 0], atol=1e-12)
    np.testing.assert_allclose(R[0] @ [1, 0, 0], [0, 1, 0], atol=1e-12)


@given(st.floats(-0.5, 0.5), st.floats(0.0, 15.0), st.floats(-0.5, 0.5))
def test_small_yaw_rate_series_matches_exact(dt, v, w):
    R1, t1 = planar_motion(np.array([dt]), np.array([v, 0.3, 0.0]), w)
    R2, t2 = planar_motion(np.array([dt]), np.array([v, 0.3, 0.0]), w + 1e-7)
    np.testing.assert_allclose(t1, t2, atol=1e-6)


@pytest.mark.parametrize("w", [0.15, 1.5, 0.0])  # series branch, sin/cos branch, no turn
def test_deskew_undoes_a_known_skew(w):
    """Simulate firing from a moving sensor, then undo it."""
    rng = np.random.default_rng(1)
    calib = builtin_calibration()
    world = rng.uniform(-30, 30, (500, 3))
    world = world[np.abs(np.arctan2(world[:, 1], world[:, 0])) < np.radians(170)]  # away from the sweep seam
    v = np.array([12.0, 0.2, 0.0])
    t_start, t_end, t_ref = 0.0, 0.1, 0.06
    T_imu_velo = np.linalg.inv(calib.T_velo_imu)
    # Iterate: a point's firing time depends on its azimuth in the moving frame.
    local = world.copy()
    for _ in range(20):
        t_fire = t_start + firing_fraction(local) * (t_end - t_start)
        R, t = planar_motion(t_fire - t_ref, v, w)  # IMU at t_fire, in the IMU frame at t_ref
        T = np.tile(np.eye(4), (len(world), 1, 1))
        T[:, :3, :3], T[:, :3, 3] = R, t
        T_velo_ref_velo_fire = calib.T_velo_imu @ T @ T_imu_velo
        inv = np.linalg.inv(T_velo_ref_velo_fire)
        local = np.einsum("nij,nj->ni", inv[:, :3, :3], world) + inv[:, :3, 3]
    back = deskew_points(local, t_start, t_end, t_ref, v, w, calib.T_velo_imu)
    np.testing.assert_allclose(back, world, atol=1e-6)
    assert np.abs(local - world).max() > 0.3  # the skew was real


def test_deskew_rejects_bad_input():
    with pytest.raises(ValueError, match="expected t_end > t_start"):
        deskew_points(np.zeros((2, 3)), 1.0, 1.0, 1.0, np.zeros(3), 0.0)
    with pytest.raises(ValueError, match=r"expected \(N, >=3\)"):
        deskew_points(np.zeros((2, 2)), 0.0, 1.0, 0.5, np.zeros(3), 0.0)
