"""Typed, frozen calibration of one KITTI recording day.

Naming follows pykitti: ``T_<to>_<from>`` is a 4x4 rigid transform from frame ``<from>`` to
``<to>``; ``P_rect_0X`` the 3x4 projection of rectified camera X from rectified camera 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError
from kittiprep.io.calib_files import read_calib_file, require
from kittiprep.io.layout import CALIB_FILES

CAMERAS = (0, 1, 2, 3)


def _frozen(name: str, a: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    if np.shape(a) != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {np.shape(a)}")
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def rigid(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 rigid transform from a 3x3 rotation and a 3-vector."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def invert_rigid(T: np.ndarray) -> np.ndarray:
    """Inverse of a 4x4 rigid transform: the general one, since KITTI's 7-digit rotations are not
    exactly orthonormal (projecting and back-projecting then round-trips exactly)."""
    if np.shape(T) != (4, 4):
        raise ValueError(f"T: expected shape (4, 4), got {np.shape(T)}")
    return np.linalg.inv(T)


@dataclass(frozen=True)
class Calibration:
    """Calibration of the rectified KITTI rig: ``T_cam0_velo`` (4, 4) Velodyne -> unrectified camera 0;
    ``R_rect_00`` (4, 4) unrectified -> rectified camera 0; ``P_rect`` ``{cam: (3, 4)}`` from rectified
    camera 0; ``image_size`` ``(width, height)``; ``T_velo_imu`` (4, 4) IMU -> Velodyne or None (no file)."""

    T_cam0_velo: np.ndarray
    R_rect_00: np.ndarray
    P_rect: dict[int, np.ndarray]
    image_size: tuple[int, int]
    T_velo_imu: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("T_cam0_velo", "R_rect_00", "T_velo_imu"):
            if name != "T_velo_imu" or self.T_velo_imu is not None:
                object.__setattr__(self, name, _frozen(name, getattr(self, name), (4, 4)))
        P = {int(cam): _frozen(f"P_rect[{cam}]", value, (3, 4)) for cam, value in self.P_rect.items()}
        object.__setattr__(self, "P_rect", P)
        w, h = self.image_size
        if w <= 0 or h <= 0:
            raise ValueError(f"image_size: expected positive (width, height), got {self.image_size}")

    @property
    def T_rect0_velo(self) -> np.ndarray:
        """(4, 4) Velodyne -> rectified camera 0."""
        return self.R_rect_00 @ self.T_cam0_velo

    def K(self, cam: int) -> np.ndarray:
        """(3, 3) intrinsics of rectified camera ``cam``."""
        return self.P_rect[cam][:, :3].copy()

    @property
    def K_cam2(self) -> np.ndarray:
        return self.K(2)

    def t_rect(self, cam: int) -> np.ndarray:
        """(3,) translation of rectified camera ``cam`` from rectified camera 0 (x_cam = x_rect0 + t)."""
        P = self.P_rect[cam]
        return np.linalg.solve(P[:, :3], P[:, 3])

    def T_cam_velo(self, cam: int) -> np.ndarray:
        """(4, 4) Velodyne -> rectified camera ``cam`` (metric; depth is its z)."""
        return rigid(np.eye(3), self.t_rect(cam)) @ self.T_rect0_velo

    @property
    def T_cam2_velo(self) -> np.ndarray:
        return self.T_cam_velo(2)

    def P_velo_to_image(self, cam: int) -> np.ndarray:
        """(3, 4) ``P_rect_0X @ R_rect_00 @ T_cam0_velo``: Velodyne point -> homogeneous pixel."""
        return self.P_rect[cam] @ self.T_rect0_velo

    @property
    def baseline(self) -> float:
        """Stereo baseline between rectified cameras 2 and 3 in metres."""
        return float(self.t_rect(2)[0] - self.t_rect(3)[0])

    @property
    def focal_length(self) -> float:
        """Horizontal focal length of the rectified colour cameras in pixels."""
        return float(self.P_rect[2][0, 0])


def _rt(calib: dict, path: Path) -> np.ndarray:
    return rigid(require(calib, "R", 9, path).reshape(3, 3), require(calib, "T", 3, path))


def calibration_from_files_content(
    cam: dict, velo: dict, imu: dict | None = None, paths: tuple = CALIB_FILES
) -> Calibration:
    """A :class:`Calibration` from parsed calibration files (``paths``: cam_to_cam, velo_to_cam,
    imu_to_velo, for errors only); KittiFormatError if a required key is missing or malformed."""
    cam_path, velo_path, imu_path = paths
    P = {c: require(cam, f"P_rect_0{c}", 12, cam_path).reshape(3, 4) for c in CAMERAS}
    R_rect = rigid(require(cam, "R_rect_00", 9, cam_path).reshape(3, 3), np.zeros(3))
    size = require(cam, "S_rect_02", 2, cam_path)
    if np.any(size <= 0) or np.any(size != np.round(size)):
        raise KittiFormatError(cam_path, f"key 'S_rect_02': expected positive integer sizes, got {size}")
    T_velo_imu = _rt(imu, Path(imu_path)) if imu is not None else None
    return Calibration(_rt(velo, Path(velo_path)), R_rect, P, (int(size[0]), int(size[1])), T_velo_imu)


def load_calibration(date_dir: str | Path) -> Calibration:
    """Read a KITTI date folder's calibration files (``calib_imu_to_velo.txt`` if present);
    KittiFormatError if a file is missing, or a required key is missing or malformed."""
    date_dir = Path(date_dir)
    paths = tuple(date_dir / name for name in CALIB_FILES)
    imu = read_calib_file(paths[2]) if paths[2].exists() else None
    cam, velo = (read_calib_file(p) for p in paths[:2])
    return calibration_from_files_content(cam, velo, imu, paths)
