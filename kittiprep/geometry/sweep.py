"""A sweep's motion for compensation, how far it can move a point, and the points near the views."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from kitbase.errors import check_choice
from kittiprep.calibration import Calibration
from kittiprep.geometry.deskew import deskew_points
from kittiprep.io.oxts import OxtsPacket

# Motion compensation moves a point by at most ~1.5 m (15 m/s over half a sweep);
# points farther than this outside the cameras' view are dropped before it.
MAX_DESKEW_SHIFT = 3.0
VELOCITY_MODELS = ("forward", "full")
DEFAULT_VELOCITY_MODEL = "forward"  # the closer to the official maps (bench/results/projection.md)


@dataclass(frozen=True)
class SweepMotion:
    """One sweep's motion, as :func:`~kittiprep.geometry.deskew.deskew_points` takes it."""

    t_start: float
    t_end: float
    t_ref: float
    velocity: tuple[float, float, float]
    yaw_rate: float

    def deskew(self, points: np.ndarray) -> np.ndarray:
        return deskew_points(points, self.t_start, self.t_end, self.t_ref, np.asarray(self.velocity), self.yaw_rate)


def max_shift(points: np.ndarray, motion: SweepMotion) -> float:
    """Upper bound (m) of how far motion compensation moves any point of the sweep."""
    half = max(motion.t_ref - motion.t_start, motion.t_end - motion.t_ref)
    reach = float(np.abs(points[:, :3]).max(initial=0.0)) * np.sqrt(3.0)  # >= the largest range
    return float(np.linalg.norm(motion.velocity)) * half + abs(motion.yaw_rate) * half * reach + 0.05


def near_view(
    points: np.ndarray, calib: Calibration, cams: Iterable[int], margin: float = MAX_DESKEW_SHIFT
) -> np.ndarray:
    """Indices of points within ``margin`` m of any camera's view frustum (deskewing moves a point less)."""
    width, height = calib.image_size
    cams = tuple(cams)
    # One frustum serves all cameras: they differ by a translation, which widens the margin.
    ref = cams[0]
    margin = margin + max(float(np.linalg.norm(calib.t_rect(c) - calib.t_rect(ref))) for c in cams)
    K, T = calib.K(ref), calib.T_cam_velo(ref)
    # Inward unit normals of the four side planes through the camera centre, in the
    # camera frame: x >= (-0.5 - cx) z / fx, x <= (W - 0.5 - cx) z / fx, same for y.
    lo_u, hi_u = (-0.5 - K[0, 2]) / K[0, 0], (width - 0.5 - K[0, 2]) / K[0, 0]
    lo_v, hi_v = (-0.5 - K[1, 2]) / K[1, 1], (height - 0.5 - K[1, 2]) / K[1, 1]
    normals = np.array([[1, 0, -lo_u], [-1, 0, hi_u], [0, 1, -lo_v], [0, -1, hi_v]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    xyz = points[:, :3].astype(np.float32, copy=False)
    # Each plane in the Velodyne frame: n . (R p + t) >= -margin.
    inside = [xyz @ (n @ T[:3, :3]).astype(np.float32) > np.float32(-margin - n @ T[:3, 3]) for n in normals]
    return np.flatnonzero(np.logical_and.reduce(inside))


def sweep_motion(
    packet: OxtsPacket, t_start: float, t_end: float, t_ref: float, model: str = DEFAULT_VELOCITY_MODEL
) -> SweepMotion:
    """Motion of a sweep from its OXTS packet; model ``forward`` ignores side slip, ``full`` does not."""
    check_choice("velocity model", model, VELOCITY_MODELS)
    velocity = (packet.vf, packet.vl, packet.vu) if model == "full" else (packet.vf, 0.0, 0.0)
    return SweepMotion(t_start, t_end, t_ref, velocity, packet.wu)
