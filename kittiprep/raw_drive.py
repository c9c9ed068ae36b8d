"""A KITTI raw drive opened for reading scans (calibration, frames, sweep timing, OXTS), checked
before any work starts; used by every stage that reads scans (``project``, ``audit-occlusions``, ``cache``)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError
from kittiprep.calibration import Calibration, load_calibration
from kittiprep.geometry.sweep import SweepMotion, sweep_motion
from kittiprep.io.frame_selection import SCAN_MISSING, image_missing
from kittiprep.io.layout import AUTO, DrivePaths
from kittiprep.io.oxts import read_oxts
from kittiprep.io.timestamps import read_timestamps
from kittiprep.io.velodyne import ROW_BYTES, read_scan


@dataclass(frozen=True)
class DriveInputs:
    """A raw drive opened for reading scans. ``frames``: those with every input (scan, images, OXTS
    packet when deskewing); ``t_start``, ``t_mid``, ``t_end``: sweep timing by frame number (None
    without deskew); ``bad``: a ``"<file>: <reason>"`` per frame left out by ``skip_bad``; ``missing``:
    ``(frame, reason)`` of the gaps (``no scan``, ``no image_03``, ``no OXTS packet``), both by frame;
    ``notice``: a line on what was done differently for this drive (no usable OXTS), else ""."""

    paths: DrivePaths
    calib: Calibration
    frames: tuple[int, ...]
    t_start: np.ndarray | None
    t_mid: np.ndarray | None
    t_end: np.ndarray | None
    bad: tuple[str, ...] = ()
    missing: tuple[tuple[int, str], ...] = ()
    notice: str = ""

    @cached_property
    def frame_set(self) -> frozenset[int]:
        return frozenset(self.frames)

    @cached_property
    def missing_reasons(self) -> dict[int, str]:
        return dict(self.missing)

    def scan(self, frame: int) -> np.ndarray:
        return read_scan(self.paths.scan(frame))

    def motion(self, frame: int, model: str) -> SweepMotion:
        """Sweep motion of ``frame`` from its OXTS packet (compensated to mid-sweep)."""
        if self.t_start is None:
            raise KittiFormatError(self.paths.scan_timestamps(), "sweep timestamps are needed for motion compensation")
        t = (float(ts[frame]) for ts in (self.t_start, self.t_end, self.t_mid))
        return sweep_motion(read_oxts(self.paths.oxts(frame)), *t, model)


def count_reasons(missing: Iterable[tuple[object, str]]) -> dict[str, int]:
    """How many frames lack each input: ``{"no scan": 3, "no image_03": 1}`` (a frame may count twice)."""
    return dict(sorted(Counter(part for _, reason in missing for part in reason.split(", ")).items()))


NO_PACKET = "no OXTS packet"  # a frame lacking only this is usable without motion compensation
NO_PACKET_HINT = "--no-deskew keeps the frames without an OXTS packet"


def render_missing(missing: Iterable[tuple[object, str]]) -> str:
    """``"no scan 3, no image_03 1"`` (or ``"none"``), with :data:`NO_PACKET_HINT` where a packet lacks."""
    counts = count_reasons(missing)
    text = ", ".join(f"{k} {v}" for k, v in counts.items()) or "none"
    return f"{text} ({NO_PACKET_HINT})" if NO_PACKET in counts else text


def _timing(paths: DrivePaths, n_needed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = []
    for which in ("start", "", "end"):
        out.append(read_timestamps(path := paths.scan_timestamps(which)))
        if len(out[-1]) < n_needed:
            expected = f"expected at least {n_needed} timestamps (one per frame number)"
            raise KittiFormatError(path, f"{expected}, got {len(out[-1])}")
    start, mid, end = out
    bad = np.nonzero(~(end[:n_needed] > start[:n_needed]))[0]
    if bad.size:
        raise KittiFormatError(paths.scan_timestamps("end"), f"sweep of frame {int(bad[0])} ends before it starts")
    return start, mid, end


def oxts_unusable(packets: set[int] | None, scans: set[int]) -> str:
    """Why a drive's OXTS cannot compensate motion, or "" (``packets``: None without ``oxts/data``)."""
    if packets is None:
        return "no OXTS data (oxts/data is missing)"
    if not packets & scans:
        return "no usable OXTS data (oxts/data holds no packet of a scanned frame)"
    return ""


def frame_gaps(frame: int, scans: set[int], images: dict[int, set[int]], packets: set[int] | None) -> str:
    """The inputs ``frame`` lacks (``"no scan, no image_03"``), or ""; ``images``: camera -> frames;
    ``packets``: None when not deskewing."""
    gaps = [] if frame in scans else [SCAN_MISSING]
    gaps += [image_missing(c) for c, have in images.items() if frame not in have]
    if packets is not None and frame in scans and frame not in packets:
        gaps.append(NO_PACKET)
    return ", ".join(gaps)


def open_drive(
    drive: str | Path, cams: tuple[int, ...], deskew: bool | None, skip_bad: bool = False, image_ext: str = AUTO
) -> tuple[DriveInputs, bool]:
    """``(inputs, deskew resolved)`` of a validated drive. A frame (of those with a scan or an image of
    ``cams``) whose scan, image or (deskewing) OXTS packet is missing is a gap, left out and listed in
    ``inputs.missing``. A malformed ``.bin`` raises KittiFormatError (naming the file and why), unless
    ``skip_bad`` records it in ``inputs.bad``; faults of the drive as a whole always raise. ``deskew``
    None: where the drive has usable OXTS data, else without motion compensation (``inputs.notice``)."""
    paths = DrivePaths.from_folder(drive, image_ext, cams)
    calib = load_calibration(paths.date_dir)
    scans = set(paths.frames())
    if not scans:
        raise KittiFormatError(paths.scan_dir, "no .bin scans in the drive")
    images = {cam: set(paths.image_frames(cam)) for cam in cams}
    packets = set(paths.oxts_frames())
    unusable = oxts_unusable(packets if paths.oxts_dir.is_dir() else None, scans)
    notice = f"{unusable}: projected without motion compensation" if deskew is None and unusable else ""
    if deskew is None:
        deskew = not unusable
    if deskew and unusable:
        raise KittiFormatError(paths.oxts_dir, f"motion compensation needs OXTS data (or pass --no-deskew): {unusable}")
    frames, bad, missing = [], [], []
    for frame in sorted(scans.union(*images.values())):
        gaps = frame_gaps(frame, scans, images, packets if deskew else None)
        if gaps:
            missing.append((frame, gaps))
            continue
        size = paths.scan(frame).stat().st_size
        if size and not size % ROW_BYTES:
            frames.append(frame)
            continue
        what = f"size {size} bytes: empty or not a multiple of {ROW_BYTES} (x, y, z, r float32)"
        if not skip_bad:
            raise KittiFormatError(paths.scan(frame), what)
        bad.append(str(KittiFormatError(paths.scan(frame), what)))
    if not frames:
        first = bad[0] if bad else f"frame {missing[0][0]}: {missing[0][1]}"
        raise KittiFormatError(paths.root, f"no frame has all its inputs (first: {first})")
    timing = _timing(paths, max(frames) + 1) if deskew else (None, None, None)
    return DriveInputs(paths, calib, tuple(frames), *timing, tuple(bad), tuple(missing), notice), deskew
