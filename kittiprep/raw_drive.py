"""A KITTI raw drive opened for reading scans: calibration, frames, sweep timing, OXTS.

The library every stage that reads scans uses (``project``, ``audit-occlusions``,
``cache``); it checks the drive before any work starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kittiprep.calibration import Calibration, load_calibration
from kittiprep.errors import KittiFormatError
from kittiprep.geometry.sweep import SweepMotion, sweep_motion
from kittiprep.io.layout import DrivePaths
from kittiprep.io.oxts import read_oxts
from kittiprep.io.timestamps import read_timestamps
from kittiprep.io.velodyne import ROW_BYTES, read_scan


@dataclass(frozen=True)
class DriveInputs:
    """A raw drive opened for reading scans.

    Attributes:
        paths: file layout.
        calib: calibration of the day.
        frames: frame indices that have a scan.
        t_start, t_mid, t_end: (F,) sweep timing per frame index (None without OXTS deskew).
        has_oxts: whether ``oxts/data`` exists.
        bad: one ``"<file>: <reason>"`` per frame left out by ``skip_bad`` (sorted by frame).
    """

    paths: DrivePaths
    calib: Calibration
    frames: tuple[int, ...]
    t_start: np.ndarray | None
    t_mid: np.ndarray | None
    t_end: np.ndarray | None
    has_oxts: bool
    bad: tuple[str, ...] = ()

    def scan(self, frame: int) -> np.ndarray:
        return read_scan(self.paths.scan(frame))

    def motion(self, frame: int, model: str) -> SweepMotion:
        """Sweep motion of ``frame`` from its OXTS packet (compensated to mid-sweep)."""
        if self.t_start is None:
            raise KittiFormatError(self.paths.timestamps("velodyne_points"), "sweep timestamps are needed for motion compensation")
        packet = read_oxts(self.paths.oxts(frame))
        return sweep_motion(packet, float(self.t_start[frame]), float(self.t_end[frame]), float(self.t_mid[frame]), model)


def _timing(paths: DrivePaths, n_needed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = []
    for which in ("start", "", "end"):
        path = paths.timestamps("velodyne_points", which)
        stamps = read_timestamps(path)
        if len(stamps) < n_needed:
            raise KittiFormatError(path, f"expected at least {n_needed} timestamps (one per frame), got {len(stamps)}")
        out.append(stamps)
    start, mid, end = out
    bad = np.nonzero(~(end[:n_needed] > start[:n_needed]))[0]
    if bad.size:
        raise KittiFormatError(paths.timestamps("velodyne_points", "end"), f"sweep of frame {int(bad[0])} ends before it starts")
    return start, mid, end


def _frame_fault(paths: DrivePaths, frame: int, cams: tuple[int, ...], deskew: bool) -> KittiFormatError | None:
    """What the pre-check finds wrong with one frame's files, or None."""
    size = paths.scan(frame).stat().st_size
    if size == 0 or size % ROW_BYTES:
        return KittiFormatError(paths.scan(frame), f"size {size} bytes: empty or not a multiple of {ROW_BYTES} (x, y, z, r float32)")
    for cam in cams:
        if not paths.image(cam, frame).is_file():
            return KittiFormatError(paths.image(cam, frame), f"image of camera {cam} for frame {frame} is missing")
    if deskew and not paths.oxts(frame).is_file():
        return KittiFormatError(paths.oxts(frame), f"OXTS packet of frame {frame} is missing")
    return None


def open_drive(drive: str | Path, cams: tuple[int, ...], deskew: bool | None,
               skip_bad: bool = False) -> tuple[DriveInputs, bool]:
    """Open and validate a drive.

    Checks the folder, the calibration, the presence of each frame's images for the
    requested cameras, the size of every ``.bin`` (a multiple of 16 bytes, not empty),
    and, when deskewing, the timestamps and OXTS packets.

    Args:
        skip_bad: leave frames with a per-frame fault (scan, image, OXTS packet) out of
            ``inputs.frames`` and record them in ``inputs.bad`` instead of raising. Faults
            of the drive as a whole (calibration, timestamps, no scans) still raise.

    Returns:
        ``(inputs, deskew)`` with ``deskew`` resolved (None -> whether OXTS exists).

    Raises:
        KittiFormatError: naming the first bad file and why.
    """
    paths = DrivePaths.from_folder(drive)
    calib = load_calibration(paths.date_dir)
    all_frames = tuple(paths.frames())
    if not all_frames:
        raise KittiFormatError(paths.scan_dir, "no .bin scans in the drive")
    has_oxts = paths.oxts_dir.is_dir()
    if deskew is None:
        deskew = has_oxts
    if deskew and not has_oxts:
        raise KittiFormatError(paths.oxts_dir, "motion compensation needs OXTS data (or pass --no-deskew)")
    frames, bad = [], []
    for frame in all_frames:
        fault = _frame_fault(paths, frame, cams, deskew)
        if fault is None:
            frames.append(frame)
        elif skip_bad:
            bad.append(str(fault))
        else:
            raise fault
    if not frames:
        raise KittiFormatError(paths.scan_dir, f"every frame is bad (first: {bad[0]})")
    timing = _timing(paths, all_frames[-1] + 1) if deskew else (None, None, None)
    return DriveInputs(paths, calib, tuple(frames), *timing, has_oxts, tuple(bad)), deskew
