"""Motion compensation ("deskewing") of a Velodyne sweep.

KITTI's HDL-64E starts each sweep facing backwards and turns clockwise seen from
above (left side first), so a point's firing time follows from its azimuth: the
fraction of the sweep done is ``(pi - atan2(y, x)) / (2 pi)`` (0.25 to the left, 0.5
straight ahead at ``timestamps.txt``, 0.75 to the right). The direction is measured,
not assumed: on the real sample frame it reproduces the official ``velodyne_raw`` map
on 89% of its pixels, the counter-clockwise reading on 24% (see the README). Each point
is in the sensor frame *at its firing time*; we move it into the sensor frame at a
reference time assuming constant velocity and yaw rate over the sweep, as read from
the frame's OXTS packet.
"""

from __future__ import annotations

import numpy as np

from kittiprep.geometry.transforms import rot_z


def firing_fraction(points: np.ndarray, dtype: type = np.float64) -> np.ndarray:
    """Fraction of the sweep completed when each point was fired.

    Args:
        points: (N, >=2) Velodyne-frame coordinates.
        dtype: precision of the angle (float32 is sub-microsecond in time).

    Returns:
        (N,) float64 in [0, 1].
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 2:
        raise ValueError(f"points: expected (N, >=2), got {points.shape}")
    az = np.arctan2(points[:, 1].astype(dtype), points[:, 0].astype(dtype))
    return (dtype(np.pi) - az).astype(np.float64) / (2.0 * np.pi)


def _turn_terms(dt: np.ndarray, yaw_rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(cos, sin, a, b)`` of a constant turn over ``dt``: the rotation by ``yaw_rate * dt``
    and the integral of R(w tau) over [0, dt], whose columns are ``(a, b)`` and ``(-b, a)``."""
    theta = yaw_rate * dt
    if np.abs(theta).max(initial=0.0) < 0.02:
        # Taylor series, truncation error < theta^4 / 24 < 7e-9 (0.5 um at 80 m); ~3x
        # cheaper than sin/cos and free of 0/0 at w ~ 0. A sweep turns ~0.01 rad at 0.2 rad/s.
        t2 = theta * theta
        return 1.0 - 0.5 * t2, theta * (1.0 - t2 / 6.0), dt * (1.0 - t2 / 6.0), 0.5 * dt * theta * (1.0 - t2 / 12.0)
    c, s = np.cos(theta), np.sin(theta)
    return c, s, s / yaw_rate, (1.0 - c) / yaw_rate


def planar_motion(dt: np.ndarray, velocity: np.ndarray, yaw_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose after ``dt`` seconds of constant body velocity and yaw rate, in the start frame.

    Args:
        dt: (N,) seconds (may be negative).
        velocity: (3,) body-frame velocity (forward, left, up) in m/s.
        yaw_rate: rad/s about the body's up axis.

    Returns:
        ``(R, t)``: (N, 3, 3) rotations and (N, 3) translations of the body at ``dt``
        expressed in the body frame at 0 (x_start = R @ x_dt + t).
    """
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
    """Move each point of a sweep into the Velodyne frame at time ``t_ref``.

    Args:
        points: (N, 3+) Velodyne points, each in the sensor frame at its firing time;
            extra columns (reflectance) are passed through.
        t_start, t_end: sweep start and end (``velodyne_points/timestamps_{start,end}.txt``).
        t_ref: time to compensate to (``velodyne_points/timestamps.txt``, mid-sweep).
        velocity: (3,) body velocity (OXTS ``vf, vl, vu``) in m/s.
        yaw_rate: OXTS ``wu`` in rad/s.
        T_velo_imu: (4, 4) IMU -> Velodyne to apply the motion at the IMU (lever arm);
            None applies it at the Velodyne, which reproduces the official maps best.

    Returns:
        (N, 3+) array of the same dtype with compensated coordinates.
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 3:
        raise ValueError(f"points: expected (N, >=3), got {points.shape}")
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
