"""Motion compensation ("deskewing") of a Velodyne sweep.

KITTI's HDL-64E starts each sweep facing backwards and turns clockwise seen from above, so
the fraction of the sweep done at a point's firing is ``(pi - atan2(y, x)) / (2 pi)`` (the
direction measured against the official ``velodyne_raw`` maps: see the README). Points move
into the sensor frame at a reference time under constant velocity and yaw rate (OXTS).
"""

from __future__ import annotations

import numpy as np

from kittiprep.geometry.transforms import as_points, rot_z


def firing_fraction(points: np.ndarray, dtype: type = np.float64) -> np.ndarray:
    """(N,) float64 in [0, 1]: the sweep done when each of (N, >=2) points fired (angle in ``dtype``)."""
    points = as_points(points, 2)
    az = np.arctan2(points[:, 1].astype(dtype), points[:, 0].astype(dtype))
    return (dtype(np.pi) - az).astype(np.float64) / (2.0 * np.pi)


def _turn_terms(dt: np.ndarray, yaw_rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(cos, sin, a, b)`` of a constant turn over ``dt``: the rotation by ``yaw_rate * dt``
    and the integral of R(w tau) over [0, dt], whose columns are ``(a, b)`` and ``(-b, a)``."""
    theta = yaw_rate * dt
    if np.abs(theta).max(initial=0.0) < 0.02:
        # Taylor series, error < theta^4 / 24 < 7e-9; cheaper than sin/cos and free of 0/0 at w ~ 0.
        t2 = theta * theta
        return 1.0 - 0.5 * t2, theta * (1.0 - t2 / 6.0), dt * (1.0 - t2 / 6.0), 0.5 * dt * theta * (1.0 - t2 / 12.0)
    c, s = np.cos(theta), np.sin(theta)
    return c, s, s / yaw_rate, (1.0 - c) / yaw_rate


def planar_motion(dt: np.ndarray, velocity: np.ndarray, yaw_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)``, (N, 3, 3) and (N, 3): the body after (N,) ``dt`` s of constant (3,) velocity
    (forward, left, up; m/s) and yaw rate (rad/s), in its frame at 0 (x_start = R @ x_dt + t)."""
    dt = np.asarray(dt, dtype=np.float64)
    vf, vl, vu = (float(v) for v in velocity)
    _, _, a, b = _turn_terms(dt, yaw_rate)
    t = np.stack([vf * a - vl * b, vf * b + vl * a, vu * dt], axis=-1)
    return rot_z(yaw_rate * dt), t


def deskew_points(
    points: np.ndarray,
    t_start: float,
    t_end: float,
    t_ref: float,
    velocity: np.ndarray,
    yaw_rate: float,
    T_velo_imu: np.ndarray | None = None,
) -> np.ndarray:
    """(N, 3+) points, each in the sensor frame at its firing time, moved into the frame at ``t_ref``
    (same dtype, extra columns passed through). Times in s; velocity (OXTS vf, vl, vu) m/s; yaw
    rate (wu) rad/s; ``T_velo_imu`` applies the motion at the IMU, None at the Velodyne."""
    points = as_points(points)
    if not t_end > t_start:
        raise ValueError(f"sweep: expected t_end > t_start, got {t_start} .. {t_end}")
    # Firing times from a float32 angle (sub-microsecond here); the motion itself in float64.
    dt = (t_start - t_ref) + firing_fraction(points, np.float32) * (t_end - t_start)
    xyz = points[:, :3].astype(np.float64)
    if T_velo_imu is not None:
        T_imu_velo = np.linalg.inv(T_velo_imu)
        xyz = xyz @ T_imu_velo[:3, :3].T + T_imu_velo[:3, 3]
    # planar_motion() applied per point, without building (N, 3, 3) matrices.
    vf, vl, vu = (float(v) for v in velocity)
    c, s, a, b = _turn_terms(dt, yaw_rate)
    x, y = xyz[:, 0].copy(), xyz[:, 1].copy()
    xyz[:, 0] = c * x - s * y + (vf * a - vl * b)
    xyz[:, 1] = s * x + c * y + (vf * b + vl * a)
    xyz[:, 2] += vu * dt
    if T_velo_imu is not None:
        xyz = xyz @ T_velo_imu[:3, :3].T + T_velo_imu[:3, 3]
    out = points.copy()
    out[:, :3] = xyz
    return out
