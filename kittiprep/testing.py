"""Long drives made cheaply from a short one, by linking its frames (for throughput,
memory and resumption tests; the scene jumps back every ``len(src)`` frames)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from kittiprep.io.layout import DrivePaths
from kittiprep.io.timestamps import read_timestamps, write_timestamps


def replicate_drive(src: DrivePaths, dst_raw: Path, n_frames: int) -> DrivePaths:
    """A drive of ``n_frames`` whose frame k links to ``src`` frame ``k % len(src)``.

    Calibration is copied; timestamps continue at the source's sweep period, so every
    file is as ``project`` expects. The scene jumps back every len(src) frames, which
    does not matter for throughput, resumption or bad-input tests.
    """
    src_frames = src.frames()
    date_dir = dst_raw / src.date
    root = date_dir / src.name
    if root.exists():
        shutil.rmtree(root)
    date_dir.mkdir(parents=True, exist_ok=True)
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt", "calib_imu_to_velo.txt"):
        shutil.copy(src.date_dir / name, date_dir / name)
    for sub, ext in (("velodyne_points", "bin"), ("oxts", "txt"), ("image_02", "png"), ("image_03", "png")):
        (root / sub / "data").mkdir(parents=True)
        for k in range(n_frames):
            os.symlink(src.root / sub / "data" / f"{src_frames[k % len(src_frames)]:010d}.{ext}", root / sub / "data" / f"{k:010d}.{ext}")
    period = 0.1036
    for sub, names in (("velodyne_points", ("", "_start", "_end")), ("oxts", ("",)), ("image_02", ("",)), ("image_03", ("",))):
        for name in names:
            stamps = read_timestamps(src.root / sub / f"timestamps{name}.txt")
            idx = np.arange(n_frames)
            out = stamps[idx % len(stamps)] + (idx // len(stamps)) * len(stamps) * period
            write_timestamps(root / sub / f"timestamps{name}.txt", out)
    return DrivePaths(root)
