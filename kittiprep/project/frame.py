"""Projection of one frame: optional motion compensation, then the z-buffered maps."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from kittiprep.calibration import Calibration
from kittiprep.geometry.deskew import deskew_points
from kittiprep.geometry.projection import project_scan
from kittiprep.geometry.sweep import SweepMotion, max_shift, near_view
from kittiprep.io.oxts import OxtsPacket

__all__ = ["SweepMotion", "VELOCITY_MODELS", "project_frame", "sweep_motion"]

VELOCITY_MODELS = ("forward", "full")


def sweep_motion(
    packet: OxtsPacket, t_start: float, t_end: float, t_ref: float, model: str = "forward", T_velo_imu: np.ndarray | None = None
) -> SweepMotion:
    """Motion of a sweep from its OXTS packet.

    Args:
        model: ``"forward"`` (forward speed and yaw rate, no side slip: the default,
            which reproduces the official KITTI maps best) or ``"full"`` (also the
            leftward and upward velocities).
    """
    if model not in VELOCITY_MODELS:
        raise ValueError(f"velocity model: expected one of {VELOCITY_MODELS}, got {model!r}")
    velocity = (packet.vf, packet.vl, packet.vu) if model == "full" else (packet.vf, 0.0, 0.0)
    return SweepMotion(t_start, t_end, t_ref, velocity, packet.wu, T_velo_imu)


def project_frame(points: np.ndarray, calib: Calibration, cams: Iterable[int] = (2, 3), motion: SweepMotion | None = None) -> dict[int, np.ndarray]:
    """Sparse depth maps of one scan in the requested cameras.

    Args:
        points: (N, 4) raw Velodyne scan.
        calib: calibration of the drive's day.
        cams: rectified camera indices (2, 3 for the colour pair).
        motion: compensate the sweep's ego-motion first, or None for a plain projection.

    Returns:
        ``{cam: (H, W) float32 depth in metres}``, 0 where there is no point.
    """
    if motion is not None:
        cams = tuple(cams)
        points = np.take(points, near_view(points, calib, cams, max_shift(points, motion)), axis=0)
        points = deskew_points(points, motion.t_start, motion.t_end, motion.t_ref, np.asarray(motion.velocity), motion.yaw_rate, motion.T_velo_imu)
    return project_scan(points, calib, cams)
