"""Small helpers for rigid transforms over arrays."""

from __future__ import annotations

import numpy as np


def rot_z(yaw: np.ndarray | float) -> np.ndarray:
    """Rotation(s) about +z. yaw: scalar or (N,) rad -> (3, 3) or (N, 3, 3)."""
    yaw = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)
