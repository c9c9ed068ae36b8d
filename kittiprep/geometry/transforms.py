"""Small helpers for point arrays and rigid transforms."""

from __future__ import annotations

import numpy as np


def rot_z(yaw: np.ndarray | float) -> np.ndarray:
    """Rotation(s) about +z. yaw: scalar or (N,) rad -> (3, 3) or (N, 3, 3)."""
    yaw = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def as_points(points: np.ndarray, columns: int = 3) -> np.ndarray:
    """``points`` as an array; ValueError unless it is (N, >= ``columns``)."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < columns:
        raise ValueError(f"points: expected (N, >={columns}), got {points.shape}")
    return points
