"""Ego-motion of the synthetic car: smooth speed (5-15 m/s) and yaw rate, flat ground.

World frame: x east, y north, z up (the frame pykitti builds from OXTS); heading 0 =
east, counter-clockwise positive, as in KITTI's OXTS ``yaw``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kittiprep.geometry.transforms import rot_z

IMU_HEIGHT = 0.93  # m; puts the Velodyne 1.73 m above the road, as on KITTI's car
DT = 1e-3  # s, integration step


@dataclass(frozen=True)
class Trajectory:
    """Densely sampled planar IMU trajectory, all (T,): ``t`` s from the first camera frame, world
    ``x``, ``y`` (m), ``yaw`` (rad), ``speed`` (m/s), ``yaw_rate`` (rad/s), ``accel`` (m/s^2)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray
    yaw_rate: np.ndarray
    accel: np.ndarray

    def sample(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """Every state interpolated at ``times`` (N,), as (N,) arrays."""
        times = np.asarray(times, dtype=np.float64)
        if times.min() < self.t[0] or times.max() > self.t[-1]:
            span = f"{self.t[0]:.3f}..{self.t[-1]:.3f}"
            raise ValueError(f"times {times.min():.3f}..{times.max():.3f} s outside the trajectory {span} s")
        return {k: np.interp(times, self.t, getattr(self, k)) for k in ("x", "y", "yaw", "speed", "yaw_rate", "accel")}

    def T_world_imu(self, times: np.ndarray) -> np.ndarray:
        """(N, 4, 4) IMU poses at ``times``."""
        s = self.sample(np.atleast_1d(times))
        T = np.tile(np.eye(4), (s["x"].size, 1, 1))
        T[:, :3, :3] = rot_z(s["yaw"])
        T[:, 0, 3], T[:, 1, 3], T[:, 2, 3] = s["x"], s["y"], IMU_HEIGHT
        return T

    def arc_length(self) -> np.ndarray:
        """(T,) distance travelled since ``t[0]``."""
        step = np.hypot(np.diff(self.x), np.diff(self.y))
        return np.concatenate([[0.0], np.cumsum(step)])


def make_trajectory(rng: np.random.Generator, t_begin: float, t_end: float) -> Trajectory:
    """Random smooth drive between ``t_begin`` and ``t_end`` s: speed 5-15 m/s, yaw rate two sinusoids
    of up to ~0.12 rad/s (enough to skew a sweep visibly and to bend the street)."""
    t = np.arange(t_begin, t_end + DT, DT)
    v0 = rng.uniform(7.0, 12.0)
    speed = v0 + rng.uniform(1.0, 3.0) * np.sin(2 * np.pi * t / rng.uniform(8, 16) + rng.uniform(0, 2 * np.pi))
    speed = np.clip(speed, 5.0, 15.0)
    yaw_rate = rng.uniform(0.03, 0.08) * np.sin(2 * np.pi * t / rng.uniform(10, 25) + rng.uniform(0, 2 * np.pi))
    yaw_rate += rng.uniform(0.0, 0.04) * np.sin(2 * np.pi * t / rng.uniform(3, 6) + rng.uniform(0, 2 * np.pi))
    heading0 = rng.uniform(-np.pi, np.pi)
    i0 = int(np.argmin(np.abs(t)))
    # Trapezoidal integration, anchored so that at t = 0 the car is at the origin with heading0.
    turned = np.concatenate([[0.0], np.cumsum(0.5 * (yaw_rate[1:] + yaw_rate[:-1]) * DT)])
    yaw = heading0 + turned - turned[i0]
    vx, vy = speed * np.cos(yaw), speed * np.sin(yaw)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (vx[1:] + vx[:-1]) * DT)])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (vy[1:] + vy[:-1]) * DT)])
    x, y = x - x[i0], y - y[i0]
    return Trajectory(t, x, y, yaw, speed, yaw_rate, np.gradient(speed, DT))
